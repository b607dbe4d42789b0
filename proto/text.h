/* text.h - user text made safe to quote in an error message (shared by proto's parsers). */
#ifndef COHRAY_TEXT_H
#define COHRAY_TEXT_H

/* Copies s into out: printable ASCII only (others, and quotes and backslashes, become '?'), at
 * most 40 characters then "...", so messages stay readable and safe to log. Thread-safe. */
void proto_sanitize(char out[48], const char *s);

#endif
