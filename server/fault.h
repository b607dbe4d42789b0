/* fault.h - allocation-failure injection, a hook for the fault tests only.
 *
 * cohray-server is linked with -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc and
 * server/fault_wrap.c, so every allocation made by the project's own code (core/, proto/,
 * server/; not the shared libraries') passes through fault_alloc_fails(). The code marks the
 * regions where a failure is to be tested - a volume load, a job's setup, an image's encoding -
 * with fault_begin(site) ... fault_end() on the thread that runs them. The environment variable
 * COHRAY_FAULT_ALLOC="load:N,job:N,encode:N" (read once by fault_configure, at start) makes the
 * N-th allocation inside the first such region of each site that reaches N fail (return NULL
 * with errno ENOMEM), once. Unset (always, outside the tests), every call here is a load of a
 * zero and a return. Other programs link the functions but not the wrapper: nothing fails.
 *
 * Thread-safe: the region is per thread; each site fires at most once per process. */
#ifndef COHRAY_FAULT_H
#define COHRAY_FAULT_H

typedef enum { FAULT_LOAD = 0, FAULT_JOB, FAULT_ENCODE, FAULT_SITES } fault_site;

/* Parses the spec ("load:1,encode:3"); NULL or "" arms nothing. Returns 0, or -1 with err for a
 * malformed spec. Call before any thread starts. */
int fault_configure(const char *spec, char err[256]);
void fault_begin(fault_site site);
void fault_end(void);
/* For the wrapper: 1 when this allocation is the one to fail. */
int fault_alloc_fails(void);

/* The other hook: COHRAY_FAULT_LOAD_DELAY_MS (main reads it) makes every volume load wait that
 * long before it reads its source, so that a test can truncate, replace or remove the file, or
 * signal the server, while a load is in flight. 0 (the default): no wait. */
void fault_set_load_delay_ms(long ms);
void fault_load_pause(void);

#endif
