/* budget.h - the memory budget for frames in flight.
 *
 * Every render reserves, before anything is allocated for it, the most its buffers can hold at
 * once: the float frame, the encoded image, and for `response: json` its base64 copy and the
 * JSON body (budget_frame_bytes). A reservation that does not fit next to the others now is
 * refused with CR_EBUSY (answered 503, Retry-After); one larger than the whole budget with
 * CR_ETOOBIG (413, naming width/height). Parts are given back as they are freed: the frame after
 * encoding, the rest when libmicrohttpd frees the response it has sent, so a slow reader keeps
 * its image counted until it has taken it.
 *
 * Thread-safe (one mutex). The struct is owned by its creator (budget_init / budget_destroy). */
#ifndef COHRAY_BUDGET_H
#define COHRAY_BUDGET_H

#include <pthread.h>
#include <stddef.h>

#include "../proto/request.h"
#include "errcode.h"

typedef struct budget {
    pthread_mutex_t mu;
    size_t cap, used; /* bytes */
    size_t peak;      /* the most used at once, for the stats */
} budget;

/* cap_bytes 0: a quarter of the physical memory. Returns 0 or a pthread error code. */
int budget_init(budget *b, size_t cap_bytes);
void budget_destroy(budget *b);

/* The bytes request r can hold at its peak (saturating at SIZE_MAX: no overflow): the float
 * frame, an isosurface's depth buffer, the encoded image, a JSON answer's base64 and body. */
size_t budget_frame_bytes(const proto_request *r);

/* Reserves n bytes: CR_OK, CR_EBUSY (not now) or CR_ETOOBIG (never), err filled on refusal. */
cr_code budget_take(budget *b, size_t n, char err[256]);
/* Gives n bytes back (n <= what was taken and not yet given). */
void budget_give(budget *b, size_t n);
size_t budget_used(budget *b);

#endif
