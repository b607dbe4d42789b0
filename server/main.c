/* main.c - cohray-server: flags and config, startup, signals and a graceful shutdown.
 *
 * Configuration is layered: built-in defaults (proto_config_default), then the config file
 * (--config FILE, or config/cohray.json when it exists), then the flags. The modules are made
 * in dependency order (metrics, pool, cache on the pool, the HTTP front on all three) and freed
 * in reverse once the front has stopped.
 *
 * SIGINT and SIGTERM are blocked in every thread (the mask is set here before any thread
 * exists, and the pool blocks everything in its workers anyway) and taken by sigwait() in one
 * dedicated thread, which runs the shutdown outside any signal handler: stop accepting, let the
 * requests in flight finish (up to shutdown_timeout_s, or until a second signal), answer what is
 * left with 503, stop the daemon. main() then frees everything and returns 0. */
#include <errno.h>
#include <limits.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "../core/stack_load.h"
#include "../proto/config.h"
#include "../proto/encode.h"
#include "../proto/presets.h"
#include "cache.h"
#include "clock.h"
#include "fault.h"
#include "http.h"
#include "job.h"
#include "metrics.h"
#include "pool.h"

#define DEFAULT_CONFIG "config/cohray.json"

static void usage(FILE *f) {
    fprintf(f,
            "usage: cohray-server [options]\n"
            "Serves the cohray HTTP API (README.md \"HTTP API\") and the viewer.\n"
            "  --config FILE    JSON config (default: " DEFAULT_CONFIG " if it exists)\n"
            "  --listen H:P     address and port (default 127.0.0.1:8080; port 0 = any free)\n"
            "  --threads N      render worker threads (0 = one per core)\n"
            "  --cache-mib N    volume cache budget in MiB\n"
            "  --data-dir DIR   where volume files are found\n"
            "  --web-dir DIR    the viewer's static files\n"
            "  --presets-dir DIR  the viewer's presets (GET /api/presets)\n"
            "  --tile-rows N    scanlines per tile when a request gives none\n"
            "  --max-body BYTES largest request body (413 beyond)\n"
            "  --max-queue N    render jobs queued or running before 503\n"
            "  --max-render-s S       a render's deadline (504 past it)\n"
            "  --frame-budget-mib N   memory for frames in flight (0: a quarter of the RAM)\n"
            "  --request-timeout-s S  for a request's header and body to arrive\n"
            "  --send-timeout-s S     for a client to take its answer\n"
            "  --max-connections-per-ip N  open connections from one address\n"
            "  -h, --help       this text\n"
            "Flags override the config file. SIGINT/SIGTERM stop gracefully (a second one stops\n"
            "at once). The admin token comes from the config's admin_token or from the\n"
            "environment variable COHRAY_ADMIN_TOKEN (which wins).\n");
}

static int parse_ll(const char *s, long long lo, long long hi, long long *out) {
    char *end;
    errno = 0;
    long long v = strtoll(s, &end, 10);
    if (!*s || *end || errno == ERANGE || v < lo || v > hi) return -1;
    *out = v;
    return 0;
}

static int parse_seconds(const char *s, double lo, double hi, double *out) {
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    if (!*s || *end || errno == ERANGE || !(v >= lo && v <= hi)) return -1;
    *out = v;
    return 0;
}

static int is_dir(const char *path) {
    struct stat st;
    return path[0] && stat(path, &st) == 0 && S_ISDIR(st.st_mode);
}

/* "--name VALUE" or "--name=VALUE": returns the value and advances *i, or NULL if argv[*i] is
 * not this option. *missing is set when the option is there without its value. */
static const char *opt_value(int argc, char **argv, int *i, const char *name, int *missing) {
    const char *a = argv[*i];
    size_t n = strlen(name);
    if (strncmp(a, name, n) != 0) return NULL;
    if (a[n] == '=') return a + n + 1;
    if (a[n] != '\0') return NULL;
    if (*i + 1 >= argc) {
        *missing = 1;
        return NULL;
    }
    return argv[++*i];
}

typedef struct flags {
    int data_dir_given;
} flags;

/* Applies the flags over cfg (the --config one was handled before). Returns 0, 1 for -h, or
 * -1 after printing what is wrong. */
static int apply_flags(int argc, char **argv, proto_config *cfg, flags *fl) {
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v;
        int missing = 0;
        long long n;
        char err[256];
        if (!strcmp(a, "-h") || !strcmp(a, "--help")) return 1;
        if ((v = opt_value(argc, argv, &i, "--config", &missing))) continue;
        if ((v = opt_value(argc, argv, &i, "--listen", &missing))) {
            char host[64];
            int port;
            if (proto_config_listen_parse(v, host, &port, err)) {
                fprintf(stderr, "cohray-server: --listen: %s\n", err);
                return -1;
            }
            snprintf(cfg->listen_host, sizeof cfg->listen_host, "%s", host);
            cfg->listen_port = port;
        } else if ((v = opt_value(argc, argv, &i, "--threads", &missing))) {
            if (parse_ll(v, 0, 1024, &n)) {
                fprintf(stderr, "cohray-server: --threads must be a whole number in 0..1024\n");
                return -1;
            }
            cfg->threads = (int)n;
        } else if ((v = opt_value(argc, argv, &i, "--cache-mib", &missing))) {
            if (parse_ll(v, 1, 1048576, &n)) {
                fprintf(stderr, "cohray-server: --cache-mib must be a whole number in "
                                "1..1048576\n");
                return -1;
            }
            cfg->cache_mib = (size_t)n;
        } else if ((v = opt_value(argc, argv, &i, "--data-dir", &missing))) {
            if (!v[0] || strlen(v) >= sizeof cfg->data_dir) {
                fprintf(stderr, "cohray-server: --data-dir must be a path of 1..511 bytes\n");
                return -1;
            }
            snprintf(cfg->data_dir, sizeof cfg->data_dir, "%s", v);
            fl->data_dir_given = 1;
        } else if ((v = opt_value(argc, argv, &i, "--web-dir", &missing))) {
            if (!v[0] || strlen(v) >= sizeof cfg->web_dir) {
                fprintf(stderr, "cohray-server: --web-dir must be a path of 1..511 bytes\n");
                return -1;
            }
            snprintf(cfg->web_dir, sizeof cfg->web_dir, "%s", v);
        } else if ((v = opt_value(argc, argv, &i, "--presets-dir", &missing))) {
            if (!v[0] || strlen(v) >= sizeof cfg->presets_dir) {
                fprintf(stderr, "cohray-server: --presets-dir must be a path of 1..511 bytes\n");
                return -1;
            }
            snprintf(cfg->presets_dir, sizeof cfg->presets_dir, "%s", v);
        } else if ((v = opt_value(argc, argv, &i, "--tile-rows", &missing))) {
            if (parse_ll(v, 1, 8192, &n)) {
                fprintf(stderr, "cohray-server: --tile-rows must be a whole number in 1..8192\n");
                return -1;
            }
            cfg->tile_rows = (int)n;
        } else if ((v = opt_value(argc, argv, &i, "--max-body", &missing))) {
            if (parse_ll(v, 1024, 1073741824, &n)) {
                fprintf(stderr, "cohray-server: --max-body must be a whole number of bytes in "
                                "1024..1073741824\n");
                return -1;
            }
            cfg->max_body_bytes = (size_t)n;
        } else if ((v = opt_value(argc, argv, &i, "--max-render-s", &missing))) {
            if (parse_seconds(v, 0.1, 86400, &cfg->max_render_s)) {
                fprintf(stderr, "cohray-server: --max-render-s must be seconds in 0.1..86400\n");
                return -1;
            }
        } else if ((v = opt_value(argc, argv, &i, "--request-timeout-s", &missing))) {
            if (parse_seconds(v, 1, 3600, &cfg->request_timeout_s)) {
                fprintf(stderr, "cohray-server: --request-timeout-s must be seconds in 1..3600\n");
                return -1;
            }
        } else if ((v = opt_value(argc, argv, &i, "--send-timeout-s", &missing))) {
            if (parse_seconds(v, 1, 86400, &cfg->send_timeout_s)) {
                fprintf(stderr, "cohray-server: --send-timeout-s must be seconds in 1..86400\n");
                return -1;
            }
        } else if ((v = opt_value(argc, argv, &i, "--frame-budget-mib", &missing))) {
            if (parse_ll(v, 0, 1048576, &n)) {
                fprintf(stderr, "cohray-server: --frame-budget-mib must be a whole number in "
                                "0..1048576\n");
                return -1;
            }
            cfg->frame_budget_mib = (size_t)n;
        } else if ((v = opt_value(argc, argv, &i, "--max-connections-per-ip", &missing))) {
            if (parse_ll(v, 1, 100000, &n)) {
                fprintf(stderr, "cohray-server: --max-connections-per-ip must be a whole number "
                                "in 1..100000\n");
                return -1;
            }
            cfg->max_connections_per_ip = (int)n;
        } else if ((v = opt_value(argc, argv, &i, "--max-queue", &missing))) {
            if (parse_ll(v, 1, 1000000, &n)) {
                fprintf(stderr, "cohray-server: --max-queue must be a whole number in "
                                "1..1000000\n");
                return -1;
            }
            cfg->max_queue = (int)n;
        } else {
            if (missing)
                fprintf(stderr, "cohray-server: %s needs a value\n", a);
            else
                fprintf(stderr, "cohray-server: unknown option %s\n", a);
            usage(stderr);
            return -1;
        }
        if (missing) {
            fprintf(stderr, "cohray-server: %s needs a value\n", a);
            return -1;
        }
    }
    return 0;
}

/* The config file named by --config (NULL if none, "" if given without a value). */
static const char *config_flag(int argc, char **argv) {
    const char *path = NULL;
    for (int i = 1; i < argc; i++) {
        int missing = 0;
        const char *v = opt_value(argc, argv, &i, "--config", &missing);
        if (v) path = v;
        if (missing) return "";
    }
    return path;
}

/* 127.0.0.0/8, ::1 or localhost: only this machine can connect. */
static int is_loopback_name(const char *h) {
    return !strcmp(h, "localhost") || !strcmp(h, "::1") || !strncmp(h, "127.", 4);
}

typedef struct shutdown_ctx {
    http_server *http;
    sigset_t set;
    double timeout_s;
} shutdown_ctx;

/* The signal thread: waits for SIGINT/SIGTERM, then stops the HTTP front gracefully. */
static void *signal_thread(void *arg) {
    shutdown_ctx *sc = arg;
    int sig = 0;
    while (sigwait(&sc->set, &sig) != 0) {
    }
    http_quiesce(sc->http);
    int active = http_active(sc->http);
    fprintf(stderr, "cohray-server: %s, stopping (%d request%s in flight, waiting up to %g s)\n",
            sig == SIGINT ? "SIGINT" : "SIGTERM", active, active == 1 ? "" : "s", sc->timeout_s);
    double end = clk_now() + sc->timeout_s;
    struct timespec tick = {0, 50 * 1000 * 1000};
    while (http_active(sc->http) > 0 && clk_now() < end) {
        /* A second signal means "now". */
        if (sigtimedwait(&sc->set, NULL, &tick) > 0) {
            fprintf(stderr, "cohray-server: second signal, stopping now\n");
            break;
        }
    }
    active = http_active(sc->http);
    if (active > 0)
        fprintf(stderr, "cohray-server: %d request%s still open, answering 503\n", active,
                active == 1 ? "" : "s");
    http_stop(sc->http);
    return NULL;
}

int main(int argc, char **argv) {
    for (int i = 1; i < argc; i++)
        if (!strcmp(argv[i], "-h") || !strcmp(argv[i], "--help")) {
            usage(stdout);
            return 0;
        }
    proto_config cfg;
    proto_config_default(&cfg);
    char err[256] = "";
    const char *cfg_path = config_flag(argc, argv);
    if (cfg_path && !cfg_path[0]) {
        fprintf(stderr, "cohray-server: --config needs a file\n");
        return 2;
    }
    if (!cfg_path && access(DEFAULT_CONFIG, F_OK) == 0) cfg_path = DEFAULT_CONFIG;
    if (cfg_path && proto_config_load(cfg_path, &cfg, err)) {
        fprintf(stderr, "cohray-server: config: %s\n", err);
        return 2;
    }
    flags fl = {0};
    int rc = apply_flags(argc, argv, &cfg, &fl);
    if (rc == 1) {
        usage(stdout);
        return 0;
    }
    if (rc < 0) return 2;
    const char *env_token = getenv("COHRAY_ADMIN_TOKEN");
    if (env_token && env_token[0]) {
        size_t tl = strlen(env_token);
        int ok = tl >= 16 && tl < sizeof cfg.admin_token;
        for (size_t k = 0; ok && k < tl; k++) ok = env_token[k] > 0x20 && env_token[k] < 0x7f;
        if (!ok) {
            fprintf(stderr, "cohray-server: COHRAY_ADMIN_TOKEN must be 16..255 printable ASCII "
                            "characters without spaces\n");
            return 2;
        }
        snprintf(cfg.admin_token, sizeof cfg.admin_token, "%s", env_token);
    }
    /* The fault tests' hook (fault.h); unset, it arms nothing. */
    if (fault_configure(getenv("COHRAY_FAULT_ALLOC"), err)) {
        fprintf(stderr, "cohray-server: %s\n", err);
        return 2;
    }
    const char *delay = getenv("COHRAY_FAULT_LOAD_DELAY_MS");
    if (delay && delay[0]) fault_set_load_delay_ms(atol(delay));

    /* Before any thread exists, so every thread inherits the mask and only sigwait() sees
     * these. A client that disconnects mid-write must not kill the server either. */
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGINT);
    sigaddset(&set, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &set, NULL);
    /* Image stacks are read through OpenImageIO, which core/ reaches only through this. */
    stack_set_reader(enc_stack_reader());
    /* The image module (OpenImageIO: EXR, image stacks) is opened on first use; a long-lived
     * server opens it now, so that a broken install fails at start, not at the first EXR. */
    /* COHRAY_IMAGE_MODULE_LAZY=1 leaves it to the first use, as cohray-render does: the valgrind
     * run of make soak needs that (valgrind 3.19 stops with SIGILL on an rdtscp instruction in
     * libhwy, which OpenImageIO's dependencies run when loaded; a run without EXR or image
     * stacks then never loads them). */
    const char *lazy = getenv("COHRAY_IMAGE_MODULE_LAZY");
    char module_err[256];
    if (!(lazy && !strcmp(lazy, "1")) && enc_module_load(module_err)) {
        fprintf(stderr, "cohray-server: %s\n", module_err);
        return 1;
    }
    signal(SIGPIPE, SIG_IGN);

    /* The data directory is not in git (make data fills it): without one the phantoms are
     * still there, so only an explicit --data-dir that does not exist is an error. */
    const char *data_dir = cfg.data_dir;
    if (!is_dir(data_dir)) {
        if (fl.data_dir_given) {
            fprintf(stderr, "cohray-server: --data-dir %s: not a directory\n", data_dir);
            return 2;
        }
        fprintf(stderr, "cohray-server: no data directory %s: serving the phantoms only\n",
                data_dir);
        data_dir = NULL;
    }
    if (!is_dir(cfg.web_dir))
        fprintf(stderr, "cohray-server: no web directory %s: GET / will answer 404\n", cfg.web_dir);

    int status = 1;
    metrics *m = metrics_new();
    pool *p = NULL;
    cache *c = NULL;
    http_server *h = NULL;
    char *presets = NULL;
    if (!m) {
        fprintf(stderr, "cohray-server: out of memory\n");
        goto done;
    }
    p = pool_new(cfg.threads, cfg.max_queue, err);
    if (!p) {
        fprintf(stderr, "cohray-server: %s\n", err);
        goto done;
    }
    c = cache_new(p, data_dir, cfg.cache_mib * (size_t)1024 * 1024, err);
    if (!c) {
        fprintf(stderr, "cohray-server: %s\n", err);
        goto done;
    }
    cache_set_max_phantom_n(c, cfg.max_phantom_n);
    for (int i = 0; i < cfg.nvolumes; i++) {
        const proto_volume_entry *ve = &cfg.volumes[i];
        if (cache_add_entry(c, data_dir, ve->id, ve->path, ve->raw ? &ve->desc : NULL, ve->spacing,
                            err) != 0 ||
            (ve->resample && cache_entry_resample(c, ve->id, 1, err) != 0)) {
            fprintf(stderr, "cohray-server: config volumes[%d]: %s\n", i, err);
            goto done;
        }
    }
    /* Presets are checked now: a broken one is the operator's to fix before serving. */
    if (is_dir(cfg.presets_dir)) {
        if (!(presets = proto_presets_json(cfg.presets_dir, err))) {
            fprintf(stderr, "cohray-server: %s\n", err);
            goto done;
        }
    } else {
        fprintf(stderr, "cohray-server: no presets directory %s: GET /api/presets lists none\n",
                cfg.presets_dir);
    }
    http_options ho = {.host = cfg.listen_host,
                       .port = cfg.listen_port,
                       .web_dir = cfg.web_dir,
                       .tile_rows = cfg.tile_rows,
                       .max_body = cfg.max_body_bytes,
                       .max_queue = cfg.max_queue,
                       .presets_json = presets,
                       .max_render_s = cfg.max_render_s,
                       .request_timeout_s = cfg.request_timeout_s,
                       .send_timeout_s = cfg.send_timeout_s,
                       .frame_budget = cfg.frame_budget_mib * (size_t)1024 * 1024,
                       .max_connections = cfg.max_connections,
                       .max_connections_per_ip = cfg.max_connections_per_ip,
                       .admin_token = cfg.admin_token,
                       .hosts = (const char(*)[256])cfg.hosts,
                       .nhosts = cfg.nhosts};
    h = http_start(&ho, p, c, m, err);
    if (!h) {
        fprintf(stderr, "cohray-server: %s\n", err);
        goto done;
    }

    if (!cfg.admin_token[0] && !is_loopback_name(cfg.listen_host))
        fprintf(stderr,
                "cohray-server: warning: listening on %s with no admin token: loading and "
                "evicting volumes are refused to every client but this machine; set "
                "admin_token (or COHRAY_ADMIN_TOKEN) to allow them remotely, and list the names "
                "clients use for this server in the config's \"hosts\"\n",
                cfg.listen_host);

    shutdown_ctx sc = {.http = h, .set = set, .timeout_s = cfg.shutdown_timeout_s};
    pthread_t st;
    if ((rc = pthread_create(&st, NULL, signal_thread, &sc)) != 0) {
        fprintf(stderr, "cohray-server: pthread_create: %s\n", strerror(rc));
        goto done;
    }
    /* Tests read the first line for the port: it must come first, and be flushed. */
    int v6 = strchr(cfg.listen_host, ':') != NULL;
    char base[128];
    snprintf(base, sizeof base, "http://%s%s%s:%d/", v6 ? "[" : "", cfg.listen_host, v6 ? "]" : "",
             http_port(h));
    printf("cohray-server listening on %s\n", base);
    printf("try: curl -o out.png '%sapi/render?volume=phantom:tangent&width=512&height=512"
           "&azimuth=30&elevation=20&materials=30,100,0.2,0.4,1,0.02;100,255,1,0.9,0.6,0.18'\n",
           base);
    printf("     (%d render threads; the viewer is at %s; Ctrl-C stops)\n", pool_threads(p), base);
    fflush(stdout);

    pthread_join(st, NULL);
    status = 0;
done:
    /* Reverse order. The pool goes before the cache: its last callbacks (a load cancelled,
     * a render's on_done) still release volumes into the cache, and reach the HTTP front
     * only to clean up, which is why http_free comes after both. */
    if (h) http_stop(h);
    pool_free(p);
    cache_free(c);
    http_free(h);
    metrics_free(m);
    free(presets);
    if (status == 0) fprintf(stderr, "cohray-server: stopped\n");
    return status;
}
