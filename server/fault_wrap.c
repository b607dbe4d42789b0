/* fault_wrap.c - the allocation wrappers that fault.h's hook needs, linked into cohray-server
 * only (with -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc; see the Makefile). */
#include <errno.h>
#include <stddef.h>

#include "fault.h"

void *__real_malloc(size_t n);
void *__real_calloc(size_t k, size_t n);
void *__real_realloc(void *p, size_t n);
void *__wrap_malloc(size_t n);
void *__wrap_calloc(size_t k, size_t n);
void *__wrap_realloc(void *p, size_t n);

void *__wrap_malloc(size_t n) {
    if (fault_alloc_fails()) {
        errno = ENOMEM;
        return NULL;
    }
    return __real_malloc(n);
}

void *__wrap_calloc(size_t k, size_t n) {
    if (fault_alloc_fails()) {
        errno = ENOMEM;
        return NULL;
    }
    return __real_calloc(k, n);
}

void *__wrap_realloc(void *p, size_t n) {
    if (fault_alloc_fails()) {
        errno = ENOMEM;
        return NULL;
    }
    return __real_realloc(p, n);
}
