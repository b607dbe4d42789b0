/* config.h - the server's configuration: built-in defaults, a JSON file (config/cohray.json),
 * and the "host:port" form of --listen.
 *
 * The daemon starts from proto_config_default(), applies the file if one is given, then its
 * command-line flags. Like requests, the file is checked strictly: every field is optional, but
 * an unknown key (usually a typo), a repeated key or a bad value is an error naming the file and
 * the key, so a mistake cannot silently leave a default in force. Plain struct, no globals. */
#ifndef COHRAY_CONFIG_H
#define COHRAY_CONFIG_H

#include <stddef.h>

#include "../core/load.h"

/* Catalog entries the file may add (README "Real data"). */
#define PROTO_MAX_VOLUMES 64
/* Names the config may add to the Host check. */
#define PROTO_MAX_HOSTS 16

typedef struct proto_volume_entry {
    char id[128];   /* the catalog id (the cache checks its spelling) */
    char path[512]; /* relative to data_dir */
    int raw;        /* "format": "raw": desc holds what the file does not say */
    vol_raw_desc desc;
    double spacing[3]; /* all 0: the file's own */
    int resample;      /* "resample": true: an irregular DICOM series is resampled */
} proto_volume_entry;

typedef struct proto_config {
    char listen_host[64];      /* a host name, an IPv4 address or an IPv6 address (no brackets) */
    int listen_port;           /* 0..65535; 0 = any free port (tests) */
    int threads;               /* worker threads, 0..1024; 0 = one per core */
    size_t cache_mib;          /* volume cache budget in MiB, >= 1 */
    char data_dir[512];        /* volumes are looked up here */
    char web_dir[512];         /* the viewer's static files */
    int tile_rows;             /* scanlines per tile when a request gives none */
    size_t max_body_bytes;     /* request body limit (413 beyond) */
    int max_queue;             /* render jobs queued or running before 503 */
    double shutdown_timeout_s; /* how long a graceful stop waits for renders in flight */
    int max_phantom_n;         /* largest "phantom:NAME:N" a request may ask for */
    char presets_dir[512];     /* the viewer's presets (GET /api/presets) */
    /* Limits (README "Limits"): */
    double max_render_s;        /* a render's deadline from its arrival (504 past it) */
    size_t frame_budget_mib;    /* memory for frames in flight; 0 = a quarter of the RAM */
    double request_timeout_s;   /* headers and body must arrive within this (and idle waits) */
    double send_timeout_s;      /* a response must be taken by the client within this */
    int max_connections;        /* open connections at once */
    int max_connections_per_ip; /* of those from one client address */
    char admin_token[256];      /* "" = none: state-changing routes from loopback only */
    int nhosts;                 /* extra names the Host header may carry (besides loopback's) */
    char hosts[PROTO_MAX_HOSTS][256];
    int nvolumes; /* entries in volumes[] */
    proto_volume_entry volumes[PROTO_MAX_VOLUMES];
} proto_config;

/* 127.0.0.1:8080, threads 0, cache 1024 MiB, "data", "web", tile_rows 8, max body 1 MiB,
 * max queue 64, shutdown timeout 10 s, max phantom 512, presets "config/presets", no volume
 * entries; max_render_s 60, frame budget 0 (a quarter of the RAM), request timeout 30 s, send
 * timeout 60 s, 1000 connections, 64 per client address, no admin token, no extra hosts. */
void proto_config_default(proto_config *c);

/* Reads the JSON object in file `path` over *c: the keys it has replace those fields, the others
 * keep their values. Keys and ranges:
 *   "listen": "host:port" (see below)      "threads": 0..1024
 *   "cache_mib": 1..1048576                "data_dir", "web_dir": non-empty, < 512 bytes
 *   "tile_rows": 1..8192                   "max_body_bytes": 1024..1073741824
 *   "max_queue": 1..1000000                "shutdown_timeout_s": 0..86400 (any real number)
 *   "max_phantom_n": 2..1024               "presets_dir": like data_dir
 *   "max_render_s": 0.1..86400             "frame_budget_mib": 0..1048576 (0: a quarter of RAM)
 *   "request_timeout_s": 1..3600           "send_timeout_s": 1..86400
 *   "max_connections": 1..100000           "max_connections_per_ip": 1..100000
 *   "admin_token": a string of 16..255 printable ASCII characters without spaces
 *   "hosts": an array of at most PROTO_MAX_HOSTS names (1..255 bytes each: a host name, an
 *     address, or "*" for any) the Host header may carry besides the loopback names
 *   "volumes": an array of at most PROTO_MAX_VOLUMES catalog entries, each an object with
 *     "id" (required), "path" (required; relative to data_dir), "spacing" ([sx, sy, sz], each
 *     finite and > 0; replaces the file's), and for a headerless file "format": "raw" with
 *     "dims" ([nx, ny, nz], each 2..16384), "type" (u8 i8 u16 i16 u32 i32 u64 i64 f32 f64),
 *     "endian" ("little" or "big"; required for types wider than a byte) and "offset" (bytes
 *     before the first sample, default 0); for a DICOM directory "series" (its SeriesNumber, a
 *     number, or its SeriesInstanceUID, a string: path becomes "PATH#series=ID") and
 *     "resample" (true: a series too irregular for one grid is resampled, dicom_load.h). Ids
 *     must differ.
 * Returns 0, or -1 with err = "PATH: KEY ..." (or "PATH: ..." / "PATH:LINE: ..." for the file as
 * a whole); *c is then unchanged. */
int proto_config_load(const char *path, proto_config *c, char err[256]);

/* Parses "host:port" for --listen and the file's "listen": "127.0.0.1:8080", "localhost:0",
 * "[::1]:8080" (an IPv6 address in brackets; host gets it without them). Rejected: a missing host
 * (":8080": say 0.0.0.0:8080 to listen on every interface, not by accident), a missing port, an
 * unbracketed IPv6 address, a port outside 0..65535 or with anything but digits. Returns 0, or
 * -1 with err (host and port are then unchanged). */
int proto_config_listen_parse(const char *s, char host[64], int *port, char err[256]);

#endif
