/* presets.h - the viewer's presets: named views of a volume (camera, materials and any other
 * render field), one JSON file each in config/presets/, served by GET /api/presets.
 *
 * A preset file is a render request (README "The request") plus "name", a title for people;
 * width and height may be left out (the viewer picks the size).
 * Each is validated as a request when the list is built, so a broken preset stops the server
 * at start-up with the file named, instead of failing in a browser later. */
#ifndef COHRAY_PRESETS_H
#define COHRAY_PRESETS_H

/* Reads every *.json file of dir (not recursive, hidden files skipped) in name order and returns
 * `{"presets": [{"id": FILE-NAME-WITHOUT-.json, ...the file's fields...}, ...]}`, malloc'd
 * (caller frees), or NULL with err naming the file and what is wrong with it. Thread-safe. */
char *proto_presets_json(const char *dir, char err[256]);

#endif
