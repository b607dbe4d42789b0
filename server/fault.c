/* fault.c - the allocation-failure hook behind fault.h. */
#include "fault.h"

#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static const char *const site_names[FAULT_SITES] = {"load", "job", "encode"};
static long armed[FAULT_SITES];       /* the N-th allocation to fail; 0 = never */
static atomic_int fired[FAULT_SITES]; /* a site fires once */
static _Thread_local int t_site = -1; /* the region this thread is in, -1 none */
static _Thread_local long t_count;    /* allocations in it so far */

int fault_configure(const char *spec, char err[256]) {
    memset(armed, 0, sizeof armed);
    if (!spec || !spec[0]) return 0;
    const char *p = spec;
    while (*p) {
        int site = -1;
        for (int i = 0; i < FAULT_SITES; i++) {
            size_t n = strlen(site_names[i]);
            if (!strncmp(p, site_names[i], n) && p[n] == ':') {
                site = i;
                p += n + 1;
                break;
            }
        }
        char *end;
        long n = site >= 0 ? strtol(p, &end, 10) : 0;
        if (site < 0 || end == p || n < 1 || (*end && *end != ',')) {
            snprintf(err, 256,
                     "COHRAY_FAULT_ALLOC \"%.100s\": want SITE:N[,SITE:N] with SITE "
                     "load, job or encode and N >= 1",
                     spec);
            return -1;
        }
        armed[site] = n;
        p = *end ? end + 1 : end;
    }
    return 0;
}

void fault_begin(fault_site site) {
    t_site = (int)site;
    t_count = 0;
}

void fault_end(void) {
    t_site = -1;
}

int fault_alloc_fails(void) {
    int s = t_site;
    if (s < 0 || !armed[s]) return 0;
    if (++t_count != armed[s]) return 0;
    return atomic_exchange(&fired[s], 1) == 0;
}

static long load_delay_ms;

void fault_set_load_delay_ms(long ms) {
    load_delay_ms = ms > 0 ? ms : 0;
}

void fault_load_pause(void) {
    if (!load_delay_ms) return;
    struct timespec ts = {load_delay_ms / 1000, (load_delay_ms % 1000) * 1000000L};
    while (nanosleep(&ts, &ts) != 0) {
    }
}
