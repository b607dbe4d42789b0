/* budget.c - the frame memory budget (see budget.h). */
#include "budget.h"

#include <assert.h>
#include <stdint.h>
#include <stdio.h>
#include <unistd.h>

#define MIB (1024.0 * 1024.0)

int budget_init(budget *b, size_t cap_bytes) {
    b->used = b->peak = 0;
    if (cap_bytes == 0) {
        long pages = sysconf(_SC_PHYS_PAGES), psz = sysconf(_SC_PAGESIZE);
        double ram = pages > 0 && psz > 0 ? (double)pages * (double)psz : 4.0 * 1024 * MIB;
        cap_bytes = ram / 4 >= (double)SIZE_MAX ? SIZE_MAX : (size_t)(ram / 4);
    }
    b->cap = cap_bytes;
    return pthread_mutex_init(&b->mu, NULL);
}

void budget_destroy(budget *b) {
    pthread_mutex_destroy(&b->mu);
}

/* a + b, saturating. */
static size_t add_sat(size_t a, size_t b) {
    return a > SIZE_MAX - b ? SIZE_MAX : a + b;
}
static size_t mul_sat(size_t a, size_t b) {
    return b && a > SIZE_MAX / b ? SIZE_MAX : a * b;
}

size_t budget_frame_bytes(const proto_request *r) {
    size_t w = r->width > 0 ? (size_t)r->width : 0, h = r->height > 0 ? (size_t)r->height : 0;
    size_t px = mul_sat(w, h);
    size_t frame = mul_sat(px, 16); /* float RGBA */
    /* The largest each encoder can write (worst case, incompressible): raw and EXR (float) 16
     * bytes a pixel, PNG 4 plus a row byte and zlib's overhead, JPEG under 3 plus its headers. */
    size_t enc;
    switch (r->format) {
    case REQ_FMT_RAW:
    case REQ_FMT_EXR:
        enc = add_sat(mul_sat(px, 16), 65536);
        break;
    case REQ_FMT_JPEG:
        enc = add_sat(mul_sat(px, 3), 65536);
        break;
    default:
        enc = add_sat(add_sat(mul_sat(px, 4), h), add_sat(mul_sat(px, 4) / 1000, 65536));
    }
    /* An isosurface also keeps a float depth per pixel, which EXR stores as a fifth channel and
     * a JSON answer carries as base64 beside the image. */
    int iso = r->opt.mode == RC_MODE_ISO;
    size_t depth = iso ? mul_sat(px, 4) : 0;
    if (iso && r->format == REQ_FMT_EXR) enc = add_sat(enc, depth);
    size_t total = add_sat(add_sat(frame, depth), enc);
    if (r->response == REQ_RESP_JSON) {
        size_t b64 = add_sat(mul_sat(enc / 3 + 1, 4), 4);
        if (iso) b64 = add_sat(b64, add_sat(mul_sat(depth / 3 + 1, 4), 4));
        total = add_sat(total, add_sat(b64, add_sat(b64, 8192))); /* base64, then the body */
    }
    return total;
}

cr_code budget_take(budget *b, size_t n, char err[256]) {
    if (n > b->cap) {
        snprintf(err, 256,
                 "this frame needs %.0f MiB of memory at its peak, more than this server's frame "
                 "budget of %.0f MiB: ask for a smaller width or height",
                 n / MIB, b->cap / MIB);
        return CR_ETOOBIG;
    }
    pthread_mutex_lock(&b->mu);
    size_t used = b->used;
    int fits = n <= b->cap - used;
    if (fits) {
        b->used = used + n;
        if (b->used > b->peak) b->peak = b->used;
    }
    pthread_mutex_unlock(&b->mu);
    if (!fits)
        snprintf(err, 256,
                 "frame memory busy: this frame needs %.0f MiB and %.0f of %.0f MiB are in use "
                 "by renders in flight (try again)",
                 n / MIB, used / MIB, b->cap / MIB);
    return fits ? CR_OK : CR_EBUSY;
}

void budget_give(budget *b, size_t n) {
    pthread_mutex_lock(&b->mu);
    assert(n <= b->used);
    b->used -= n <= b->used ? n : b->used;
    pthread_mutex_unlock(&b->mu);
}

size_t budget_used(budget *b) {
    pthread_mutex_lock(&b->mu);
    size_t u = b->used;
    pthread_mutex_unlock(&b->mu);
    return u;
}
