/* errmsg.h - how a function fills the caller's error message: every fallible function takes a
 * char err[256] and writes one line there that a person can act on. One formatter for the files
 * that format many (the loaders' prefixed form is sample_io.h's sio_fail). */
#ifndef COHRAY_ERRMSG_H
#define COHRAY_ERRMSG_H

/* printf into err (256 bytes, truncated to fit; err may be NULL: nothing is written). Returns
 * -1, the error code, so that `return errmsg_set(err, ...);` fails in one line. Thread-safe. */
int errmsg_set(char *err, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

#endif
