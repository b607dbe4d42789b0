/* text.h - what proto's parsers share about text: quoting user text in error messages, and
 * reading a whole small text file (the config, a preset). */
#ifndef COHRAY_TEXT_H
#define COHRAY_TEXT_H

#include <stddef.h>

/* Copies s into out: printable ASCII only (others, and quotes and backslashes, become '?'), at
 * most 40 characters then "...", so messages stay readable and safe to log. Thread-safe. */
void proto_sanitize(char out[48], const char *s);

/* The whole file at path, NUL-terminated, in a malloc'd buffer (caller frees) with its length
 * in *len (may be NULL); NULL with err ("PATH: why") when it cannot be read or is larger than
 * max bytes ("larger than MAX bytes: not WHAT"). Thread-safe. */
char *proto_read_file(const char *path, size_t max, const char *what, size_t *len, char err[256]);

/* Whether s is a number and nothing else (a query parameter's value): only sign, digits, '.' and
 * exponent characters (strtod alone would also take leading spaces, hex, "inf" and "nan"), all
 * of it consumed, finite. Returns 0 with *out set, or -1. Thread-safe. */
int proto_number_text(const char *s, double *out);

#endif
