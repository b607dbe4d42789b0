-- soak.lua - the request mix of make soak (bench/soak.sh), for wrk.
--
-- Each request is one of (by a per-thread counter, so the mix is exact):
--   6 in 10  phantom:tangent 128x128 PNG, one of 4 views
--   3 in 10  ct-head 256x256 JPEG, one of 2 views (phantom:ml 256x256 when there is no CT)
--   1 in 10  a bad body (bad JSON, an unknown field, a width out of range, in turn): 400
-- The slow reference renders that disconnect early run beside wrk (soak.sh), since wrk cannot
-- drop a request. Every 200 answer is compared byte for byte with the same request rendered
-- alone before the run (soak.sh writes those to $SOAK_DIR/ref-K.bin): a thread's connections
-- answer in any order, so a body is identical when it equals one of the references (the views
-- all differ, so no wrong image can pass for another's). Status counts and the comparison are
-- gathered from every thread in done().
local dir = os.getenv("SOAK_DIR") or "bench/out/soak"
local ct = os.getenv("SOAK_CT") or "ct-head"

local M = '"materials":[{"range":[30,100],"color":[0.2,0.4,1],"extinction":0.02},' ..
          '{"range":[100,255],"color":[1,0.9,0.6],"opacity":0.18}]'
local MCT = '"materials":[{"range":[300,3000],"color":[1,0.95,0.85],"opacity":0.2}]'
local good = {}
for k = 0, 3 do
  good[#good + 1] = '{"volume":"phantom:tangent","width":128,"height":128,' ..
    '"camera":{"azimuth":' .. (k * 30) .. ',"elevation":20},' .. M .. '}'
end
for k = 0, 1 do
  good[#good + 1] = '{"volume":"' .. ct .. '","width":256,"height":256,"format":"jpeg",' ..
    '"camera":{"azimuth":' .. (90 + k * 45) .. ',"elevation":10},' .. MCT .. '}'
end
local bad = {
  '{"volume": "phantom:tangent", ',
  '{"volume":"phantom:tangent","width":64,"height":64,"colour":1,' .. M .. '}',
  '{"volume":"phantom:tangent","width":0,"height":64,' .. M .. '}',
}

-- The order of a thread's requests: 6 tangent, 3 CT, 1 bad per ten.
local plan = {1, 5, 2, 3, 6, 4, 1, 5, 2, 0}

local threads = {}
function setup(thread)
  table.insert(threads, thread)
end

local n, refs = 0, {}
-- Per-thread counters: plain numbers, which thread:get can copy out in done().
same, differ = 0, 0
s200, s400, s503, s504, sother = 0, 0, 0, 0, 0

function init(args)
  for i = 1, #good do
    local f = io.open(dir .. "/ref-" .. i .. ".bin", "rb")
    if f then refs[i] = f:read("*a"); f:close() end
  end
end

function request()
  n = n + 1
  local k = plan[(n - 1) % #plan + 1]
  local body
  if k == 0 then
    body = bad[(math.floor(n / #plan)) % #bad + 1]
  else
    body = good[k]
  end
  return wrk.format("POST", "/api/render", {["Content-Type"] = "application/json"}, body)
end

function response(status, headers, body)
  if status == 200 then s200 = s200 + 1
  elseif status == 400 then s400 = s400 + 1
  elseif status == 503 then s503 = s503 + 1
  elseif status == 504 then s504 = s504 + 1
  else sother = sother + 1 end
  if status == 200 then
    local hit = false
    for _, r in pairs(refs) do
      if body == r then hit = true; break end
    end
    if hit then same = same + 1 else differ = differ + 1 end
  end
end

function done(summary, latency, requests)
  local k = {"s200", "s400", "s503", "s504", "sother"}
  local total, s, d = {0, 0, 0, 0, 0}, 0, 0
  for _, t in ipairs(threads) do
    for i, name in ipairs(k) do total[i] = total[i] + t:get(name) end
    s = s + t:get("same")
    d = d + t:get("differ")
  end
  print(string.format("soak-status: 200=%d 400=%d 503=%d 504=%d other=%d", total[1], total[2],
    total[3], total[4], total[5]))
  print(string.format("soak-identical: %d of %d", s, s + d))
  print(string.format("soak-latency-ms: p50 %.1f p90 %.1f p99 %.1f max %.1f",
    latency:percentile(50) / 1000, latency:percentile(90) / 1000,
    latency:percentile(99) / 1000, latency.max / 1000))
  print(string.format("soak-rate: %.1f req/s, %d requests, %d socket errors (connect %d, read %d, " ..
    "write %d, timeout %d)", summary.requests / (summary.duration / 1e6), summary.requests,
    summary.errors.connect + summary.errors.read + summary.errors.write + summary.errors.timeout,
    summary.errors.connect, summary.errors.read, summary.errors.write, summary.errors.timeout))
end
