/* errcode.h - the server's error codes: what went wrong, as a value the caller can act on.
 *
 * The cache, the job, the frame budget and the HTTP front return one of these (and fill a
 * message, `char err[256]`, for people); http_reply.c maps each to its HTTP status in one table,
 * so no status is ever chosen by reading the message. Loaders (core/) still return NULL and a
 * message: the cache reports those as CR_EIO. */
#ifndef COHRAY_ERRCODE_H
#define COHRAY_ERRCODE_H

typedef enum cr_code {
    CR_OK = 0,
    CR_EINVAL,     /* the request is malformed or invalid (400) */
    CR_ENOENT,     /* no such volume or route (404) */
    CR_ENOMEM,     /* out of memory (500) */
    CR_EBUSY,      /* full now: queue, frame memory or cache; try again (503, Retry-After) */
    CR_ETIMEDOUT,  /* the request's deadline passed (504) */
    CR_ETOOBIG,    /* can never fit this server's limits (413) */
    CR_EIO,        /* a volume could not be read, or an image not encoded (500) */
    CR_EINUSE,     /* in use by other requests (409) */
    CR_EAUTH,      /* an admin token is needed or wrong (401) */
    CR_EFORBIDDEN, /* not from here: a remote or cross-origin caller, or a Host not ours (403) */
    CR_ESHUTDOWN,  /* the server is stopping (503) */
    CR_ECANCELED,  /* the client went away: nobody to answer */
    CR_CODE_COUNT
} cr_code;

/* "EINVAL", ... for logs and tests. */
const char *cr_code_name(cr_code c);

#endif
