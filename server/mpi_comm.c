/* mpi_comm.c - MPI behind mpi_comm.h (OpenMPI from Debian; any MPI-3 works). */
#include "mpi_comm.h"

#include <limits.h>
#include <mpi.h>
#include <stdio.h>

static void mpi_err(int rc, const char *what, char err[256]) {
    char s[MPI_MAX_ERROR_STRING];
    int n = 0;
    if (MPI_Error_string(rc, s, &n) != MPI_SUCCESS) snprintf(s, sizeof s, "error %d", rc);
    snprintf(err, 256, "%s: %.200s", what, s);
}

int mc_init(int *argc, char ***argv, char err[256]) {
    int got = 0, rc = MPI_Init_thread(argc, argv, MPI_THREAD_FUNNELED, &got);
    if (rc != MPI_SUCCESS) return mpi_err(rc, "MPI_Init_thread", err), -1;
    /* Errors come back as codes (reported, then mc_abort), not as MPI's own abort. */
    MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
    return 0;
}

void mc_finalize(void) {
    MPI_Finalize();
}

int mc_rank(void) {
    int r = 0;
    MPI_Comm_rank(MPI_COMM_WORLD, &r);
    return r;
}

int mc_size(void) {
    int n = 1;
    MPI_Comm_size(MPI_COMM_WORLD, &n);
    return n;
}

void mc_abort(int code) {
    MPI_Abort(MPI_COMM_WORLD, code);
}

int mc_bcast(void *buf, size_t n, int root, char err[256]) {
    if (n > INT_MAX) return snprintf(err, 256, "broadcast of %zu bytes: too large", n), -1;
    int rc = MPI_Bcast(buf, (int)n, MPI_BYTE, root, MPI_COMM_WORLD);
    if (rc != MPI_SUCCESS) return mpi_err(rc, "MPI_Bcast", err), -1;
    return 0;
}

int mc_all_ok(int ok) {
    int mine = ok != 0, all = 0;
    if (MPI_Allreduce(&mine, &all, 1, MPI_INT, MPI_MIN, MPI_COMM_WORLD) != MPI_SUCCESS) return 0;
    return all;
}

double mc_max(double x) {
    double m = x;
    MPI_Allreduce(&x, &m, 1, MPI_DOUBLE, MPI_MAX, MPI_COMM_WORLD);
    return m;
}

int mc_alltoallv(const void *send, const int *scount, const int *sdispl, void *recv,
                 const int *rcount, const int *rdispl, char err[256]) {
    int rc = MPI_Alltoallv(send, scount, sdispl, MPI_BYTE, recv, rcount, rdispl, MPI_BYTE,
                           MPI_COMM_WORLD);
    if (rc != MPI_SUCCESS) return mpi_err(rc, "MPI_Alltoallv", err), -1;
    return 0;
}

int mc_gatherv(const void *send, int n, void *recv, const int *count, const int *displ, int root,
               char err[256]) {
    int rc = MPI_Gatherv(send, n, MPI_BYTE, recv, count, displ, MPI_BYTE, root, MPI_COMM_WORLD);
    if (rc != MPI_SUCCESS) return mpi_err(rc, "MPI_Gatherv", err), -1;
    return 0;
}
