/* test_budget.c - server/budget: a frame's peak bytes (float frame, encoded image, a JSON
 * answer's base64 and body) without overflow at the largest size, CR_EBUSY when a reservation
 * does not fit now, CR_ETOOBIG when it never can, and bytes given back. */
#include <stdint.h>
#include <string.h>

#include "../server/budget.h"
#include "check.h"

int main(void) {
    proto_request r;
    proto_request_default(&r);
    r.width = 8192;
    r.height = 8192;
    r.format = REQ_FMT_RAW;
    size_t px = (size_t)8192 * 8192;
    size_t raw = budget_frame_bytes(&r);
    CHECK(raw >= 2 * px * 16 && raw < 2 * px * 16 + (1 << 20), "8192² raw: %zu bytes", raw);
    r.response = REQ_RESP_JSON;
    size_t js = budget_frame_bytes(&r);
    /* frame + raw + base64 (4/3 of raw) + the body holding it */
    CHECK(js >= px * 16 * 2 + 2 * (px * 16 / 3 * 4) && js > raw, "8192² raw json: %zu", js);
    r.response = REQ_RESP_IMAGE;
    r.format = REQ_FMT_JPEG;
    size_t jpg = budget_frame_bytes(&r);
    CHECK(jpg > px * 16 && jpg < raw, "8192² jpeg: %zu", jpg);
    r.width = -5; /* never valid, never a wrap */
    CHECK(budget_frame_bytes(&r) < (1 << 20), "negative width: %zu", budget_frame_bytes(&r));

    budget b;
    char err[256];
    CHECK(budget_init(&b, 1000) == 0, "init");
    CHECK(budget_take(&b, 600, err) == CR_OK, "600 of 1000");
    CHECK(budget_take(&b, 500, err) == CR_EBUSY && strstr(err, "try again"), "500 more: %s", err);
    CHECK(budget_take(&b, 1001, err) == CR_ETOOBIG && strstr(err, "budget"), "1001: %s", err);
    CHECK(budget_take(&b, 400, err) == CR_OK && budget_used(&b) == 1000, "400 more: %zu",
          budget_used(&b));
    budget_give(&b, 600);
    CHECK(budget_used(&b) == 400, "after giving 600 back: %zu", budget_used(&b));
    CHECK(budget_take(&b, 600, err) == CR_OK, "600 again");
    budget_give(&b, 1000);
    CHECK(budget_used(&b) == 0 && b.peak == 1000, "all back: %zu (peak %zu)", budget_used(&b),
          b.peak);
    budget_destroy(&b);
    CHECK(budget_init(&b, 0) == 0 && b.cap > 0, "0: a quarter of the RAM, %zu bytes", b.cap);
    budget_destroy(&b);
    return CHECK_DONE();
}
