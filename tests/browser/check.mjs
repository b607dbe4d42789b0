// check.mjs - counted checks for the browser tests, like tests/check.h for the C tests: each
// check prints one line ("ok" or "FAIL" with what was seen), and summary() prints
// "NAME: N passed, N failed" and returns the number failed.
export function checker(name) {
  let pass = 0, fail = 0;
  return {
    ok(cond, what, detail = '') {
      if (cond) {
        pass++;
        console.log(`ok   ${what}`);
      } else {
        fail++;
        console.log(`FAIL ${what}${detail ? ': ' + detail : ''}`);
      }
      return !!cond;
    },
    // A check that could not even be attempted (its setup threw): counted as failed.
    broken(what, err) {
      fail++;
      console.log(`FAIL ${what}: ${err && err.stack ? err.stack.split('\n').slice(0, 3).join(' | ') : err}`);
    },
    summary() {
      console.log(`${name}: ${pass} passed, ${fail} failed`);
      return fail;
    },
    get failed() { return fail; },
  };
}
