/* http_guard.c - who may do what, checked before any route runs (README "Who may do what"):
 *
 *   - no control byte in the decoded path or in a query parameter (a %00 would otherwise cut the
 *     string short: "?width=6%004" must not render 6 pixels wide): 400 naming the parameter;
 *   - the Host header names this server: a loopback name, an IP literal, or a name the config's
 *     "hosts" lists, so that a page on another name cannot reach it by DNS rebinding: 403;
 *   - routes that change server state (POST /api/volumes/{id}/load, DELETE /api/volumes/{id})
 *     come from no other origin (a page's Origin header must be this host: 403), and carry the
 *     admin token when one is configured (Authorization: Bearer TOKEN, compared in constant
 *     time: 401), or else come from a loopback address (403).
 *
 * HTTP thread only; reads the server's fixed settings. */
#include "http_internal.h"

#include <arpa/inet.h>
#include <ctype.h>
#include <netinet/in.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/socket.h>

int http_route_mutates(route r, int method) {
    return (r == R_VOLUME_LOAD && method == M_POST) || (r == R_VOLUME && method == M_DELETE);
}

static int hexv(char ch) {
    return ch <= '9' ? ch - '0' : (ch | 0x20) - 'a' + 10;
}

size_t http_unescape(void *cls, struct MHD_Connection *conn, char *s) {
    (void)cls;
    (void)conn;
    char *w = s;
    const char *r = s;
    while (*r) {
        if (r[0] == '%' && isxdigit((unsigned char)r[1]) && isxdigit((unsigned char)r[2])) {
            int v = hexv(r[1]) << 4 | hexv(r[2]);
            *w++ = v ? (char)v : '\x01'; /* a NUL would end the string: keep it visible */
            r += 3;
        } else {
            *w++ = *r++;
        }
    }
    *w = '\0';
    return (size_t)(w - s);
}

static int has_control(const char *s) {
    for (; s && *s; s++)
        if ((unsigned char)*s < 0x20 || *s == 0x7f) return 1;
    return 0;
}

/* s shown safely in a message or field: control bytes as '?', at most 40 bytes. */
static void shown(char out[48], const char *s) {
    size_t i = 0;
    for (; i < 40 && s[i]; i++) out[i] = (unsigned char)s[i] < 0x20 || s[i] == 0x7f ? '?' : s[i];
    out[i] = '\0';
}

typedef struct arg_scan {
    const char *bad;
} arg_scan;

static enum MHD_Result scan_arg(void *cls, enum MHD_ValueKind kind, const char *key,
                                const char *value) {
    (void)kind;
    arg_scan *a = cls;
    if (has_control(key) || has_control(value)) {
        a->bad = key;
        return MHD_NO;
    }
    return MHD_YES;
}

/* The host part of a Host header value ("name:port", "[v6]:port", "name"), lowercased. */
static void host_name(const char *h, char out[256]) {
    size_t n;
    if (h[0] == '[') {
        const char *e = strchr(h, ']');
        n = e ? (size_t)(e - h + 1) : strlen(h);
    } else {
        const char *colon = strrchr(h, ':');
        n = colon ? (size_t)(colon - h) : strlen(h);
    }
    if (n > 255) n = 255;
    for (size_t i = 0; i < n; i++) out[i] = (char)tolower((unsigned char)h[i]);
    out[n] = '\0';
    if (n > 1 && out[n - 1] == '.') out[n - 1] = '\0'; /* "localhost." */
}

static int host_ok(const http_server *s, const char *host) {
    if (s->any_host) return 1;
    char name[256];
    host_name(host, name);
    /* IP literals cannot be rebound: a page can only reach them by that very address. */
    unsigned char a[16];
    if (name[0] == '[') {
        char v6[256];
        snprintf(v6, sizeof v6, "%.*s", (int)strlen(name) - 2, name + 1);
        if (inet_pton(AF_INET6, v6, a) == 1) return 1;
    } else if (inet_pton(AF_INET, name, a) == 1) {
        return 1;
    }
    if (!strcmp(name, "localhost")) return 1;
    for (int i = 0; i < s->nhosts; i++)
        if (!strcasecmp(name, s->hosts[i])) return 1;
    return 0;
}

/* The Origin header names this very host (scheme://HOST with HOST the Host header's value). */
static int same_origin(const char *origin, const char *host) {
    const char *p = strstr(origin, "://");
    return p && host && !strcasecmp(p + 3, host);
}

static int peer_loopback(struct MHD_Connection *conn) {
    const union MHD_ConnectionInfo *ci =
        MHD_get_connection_info(conn, MHD_CONNECTION_INFO_CLIENT_ADDRESS);
    const struct sockaddr *sa = ci ? ci->client_addr : NULL;
    if (!sa) return 0;
    if (sa->sa_family == AF_INET)
        return (ntohl(((const struct sockaddr_in *)sa)->sin_addr.s_addr) >> 24) == 127;
    if (sa->sa_family == AF_INET6) {
        const struct in6_addr *a6 = &((const struct sockaddr_in6 *)sa)->sin6_addr;
        if (IN6_IS_ADDR_LOOPBACK(a6)) return 1;
        return IN6_IS_ADDR_V4MAPPED(a6) && a6->s6_addr[12] == 127;
    }
    return 0;
}

/* Equal without an early exit: the time depends on the configured token's length only. */
static int token_eq(const char *given, size_t gn, const char *want, size_t wn) {
    unsigned char d = gn != wn;
    for (size_t i = 0; i < wn; i++)
        d |= (unsigned char)(i < gn ? given[i] : 0) ^ (unsigned char)want[i];
    return d == 0;
}

cr_code http_guard(req_ctx *c, char msg[256], char field[64]) {
    http_server *s = c->s;
    char show[48];
    field[0] = '\0';
    if (has_control(c->url)) {
        snprintf(field, 64, "%s",
                 c->rt == R_VOLUME || c->rt == R_VOLUME_LOAD || c->rt == R_VOLUME_HIST ||
                         c->rt == R_VOLUME_RENDER
                     ? "volume"
                     : "path");
        snprintf(msg, 256,
                 "the path contains a NUL byte or another control character (%%00..%%1F, %%7F)");
        return CR_EINVAL;
    }
    arg_scan a = {NULL};
    MHD_get_connection_values(c->conn, MHD_GET_ARGUMENT_KIND, scan_arg, &a);
    if (a.bad) {
        shown(show, a.bad);
        snprintf(field, 64, "%s", show);
        snprintf(msg, 256,
                 "query parameter '%s' contains a NUL byte or another control character "
                 "(%%00..%%1F, %%7F)",
                 show);
        return CR_EINVAL;
    }
    const char *host = MHD_lookup_connection_value(c->conn, MHD_HEADER_KIND, MHD_HTTP_HEADER_HOST);
    if (host && !host_ok(s, host)) {
        shown(show, host);
        snprintf(msg, 256,
                 "Host '%s' is not a name of this server (the config's \"hosts\" adds names)",
                 show);
        return CR_EFORBIDDEN;
    }
    if (!http_route_mutates(c->rt, c->method)) return CR_OK;
    const char *origin = MHD_lookup_connection_value(c->conn, MHD_HEADER_KIND, "Origin");
    if (origin && !same_origin(origin, host)) {
        snprintf(msg, 256, "requests from another origin may not change server state");
        return CR_EFORBIDDEN;
    }
    if (s->token_len) {
        const char *auth =
            MHD_lookup_connection_value(c->conn, MHD_HEADER_KIND, MHD_HTTP_HEADER_AUTHORIZATION);
        const char *tok = auth && !strncasecmp(auth, "Bearer ", 7) ? auth + 7 : "";
        if (!token_eq(tok, strlen(tok), s->token, s->token_len)) {
            snprintf(msg, 256,
                     "this route changes server state: it needs the admin token "
                     "(Authorization: Bearer TOKEN)");
            return CR_EAUTH;
        }
    } else if (!peer_loopback(c->conn)) {
        snprintf(msg, 256,
                 "this route changes server state: only from this machine while no admin token "
                 "is configured");
        return CR_EFORBIDDEN;
    }
    return CR_OK;
}

int http_guard_init(http_server *s, const http_options *o) {
    if (o->admin_token && o->admin_token[0]) {
        snprintf(s->token, sizeof s->token, "%s", o->admin_token);
        s->token_len = strlen(s->token);
    }
    if (o->nhosts > 0 && o->hosts) {
        s->hosts = calloc((size_t)o->nhosts, sizeof *s->hosts);
        if (!s->hosts) return -1;
        for (int i = 0; i < o->nhosts; i++) {
            snprintf(s->hosts[i], sizeof s->hosts[i], "%s", o->hosts[i]);
            if (!strcmp(s->hosts[i], "*")) s->any_host = 1;
        }
        s->nhosts = o->nhosts;
    }
    return 0;
}
