/* http_static.c - the viewer: static files from the web directory, regular files of a known
 * type only, never a path outside it. */
#include "http_internal.h"

#include <fcntl.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>
#include "../core/sample_io.h"

static const char *content_type(const char *path) {
    static const struct {
        const char *ext, *type;
    } types[] = {
        {"html", "text/html; charset=utf-8"},
        {"htm", "text/html; charset=utf-8"},
        {"js", "text/javascript; charset=utf-8"},
        {"mjs", "text/javascript; charset=utf-8"},
        {"css", "text/css; charset=utf-8"},
        {"png", "image/png"},
        {"svg", "image/svg+xml"},
        {"json", "application/json"},
        {"ico", "image/x-icon"},
        {"txt", "text/plain; charset=utf-8"},
        {"jpg", "image/jpeg"},
        {"jpeg", "image/jpeg"},
        {"wasm", "application/wasm"},
    };
    const char *slash = strrchr(path, '/');
    const char *dot = strrchr(slash ? slash : path, '.');
    if (!dot) return NULL;
    for (size_t i = 0; i < sizeof types / sizeof types[0]; i++)
        if (!strcasecmp(dot + 1, types[i].ext)) return types[i].type;
    return NULL;
}

/* Opens the file a static path names, or returns -1 (answered 404: it does not exist, is not a
 * regular file of a served type, or lies outside the web directory). */
static int open_static(http_server *s, const char *url, const char **type, size_t *size) {
    if (!s->web_real || url[0] != '/') return -1;
    /* No ".." segment at all, even one that would stay inside: the path is a name, not a
     * walk. realpath below catches symlinks that lead out. */
    for (const char *p = url; *p;) {
        while (*p == '/') p++;
        const char *e = strchr(p, '/');
        size_t n = e ? (size_t)(e - p) : strlen(p);
        if (n == 2 && p[0] == '.' && p[1] == '.') return -1;
        p += n;
    }
    char path[PATH_MAX], real[PATH_MAX];
    size_t ul = strlen(url);
    int w = snprintf(path, sizeof path, "%s%s%s", s->web_real, url,
                     url[ul - 1] == '/' ? "index.html" : "");
    if (w < 0 || (size_t)w >= sizeof path) return -1;
    if (!realpath(path, real)) return -1;
    if (!sio_under(s->web_real, real)) return -1;
    *type = content_type(real);
    if (!*type) return -1;
    /* O_NONBLOCK: a FIFO (or a device) would block the HTTP thread in open(); the type is
     * checked on what was opened, so nothing can be swapped in between. */
    int fd = open(real, O_RDONLY | O_CLOEXEC | O_NONBLOCK | O_NOCTTY);
    if (fd < 0) return -1;
    struct stat st;
    if (fstat(fd, &st) || !S_ISREG(st.st_mode)) {
        close(fd);
        return -1;
    }
    *size = (size_t)st.st_size;
    return fd;
}

enum MHD_Result http_handle_static(req_ctx *c) {
    const char *type = NULL;
    size_t size = 0;
    int fd = open_static(c->s, c->url, &type, &size);
    if (fd < 0) return http_not_found(c, c->url);
    if (!(c->method & (M_GET | M_HEAD))) {
        close(fd);
        return http_method_not_allowed(c, "GET, HEAD, OPTIONS");
    }
    struct MHD_Response *r = MHD_create_response_from_fd(size, fd); /* owns fd now */
    if (!r) {
        close(fd);
        return http_reply_error(c, MHD_HTTP_INTERNAL_SERVER_ERROR, "cannot serve the file", "");
    }
    MHD_add_response_header(r, MHD_HTTP_HEADER_CONTENT_TYPE, type);
    /* The viewer changes with the server: revalidate rather than run a stale copy. */
    MHD_add_response_header(r, MHD_HTTP_HEADER_CACHE_CONTROL, "no-cache");
    http_add_common(r);
    return http_reply(c, MHD_HTTP_OK, r);
}
