/* presets.h - the viewer's presets: named views of a volume (camera, materials and any other
 * render field), one JSON file each in config/presets/, served by GET /api/presets.
 *
 * A preset file is a render request (README "The request") plus "name", a title for people;
 * width and height may be left out (the viewer picks the size).
 * Each is validated as a request when the list is built, so a broken preset stops the server
 * at start-up with the file named, instead of failing in a browser later. */
#ifndef COHRAY_PRESETS_H
#define COHRAY_PRESETS_H

#include "request.h"

/* Reads every *.json file of dir (not recursive, hidden files skipped) in name order and returns
 * `{"presets": [{"id": FILE-NAME-WITHOUT-.json, ...the file's fields...}, ...]}`, malloc'd
 * (caller frees), or NULL with err naming the file and what is wrong with it. Thread-safe. */
char *proto_presets_json(const char *dir, char err[256]);

/* The preset file at path as a render request (the size lent as 64x64 when it has none, the
 * volume as the preset names it), with the same checks. Returns 0, or -1 with err naming the
 * file. For tools (bench/accuracy) that render a preset's view. */
int proto_preset_load(const char *path, proto_request *r, char err[256]);

#endif
