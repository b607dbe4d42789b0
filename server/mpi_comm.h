/* mpi_comm.h - the one seam to MPI (server/mpi_comm.c is the only file that includes mpi.h):
 * start and stop, the rank and the rank count, and the few collectives cohray-mpi uses, on
 * MPI_COMM_WORLD, all in bytes. Every function is a collective unless said: all ranks call it,
 * in the same order. Called from one thread per rank (MPI_THREAD_FUNNELED: the render threads
 * never call MPI). Buffers are the caller's. Functions return 0, or -1 with err filled. */
#ifndef COHRAY_MPI_COMM_H
#define COHRAY_MPI_COMM_H

#include <stddef.h>

int mc_init(int *argc, char ***argv, char err[256]);
void mc_finalize(void);
int mc_rank(void); /* not a collective */
int mc_size(void); /* not a collective */
/* Ends every rank (a rank that cannot go on while the others wait in a collective). */
void mc_abort(int code);

int mc_bcast(void *buf, size_t n, int root, char err[256]);
/* 1 when every rank passed ok != 0, else 0 (an error on one rank stops them all together). */
int mc_all_ok(int ok);
/* The largest of every rank's x, on every rank. */
double mc_max(double x);
/* Each rank sends scount[p] bytes at send + sdispl[p] to rank p and receives rcount[p] bytes
 * from rank p at recv + rdispl[p] (MPI_Alltoallv). */
int mc_alltoallv(const void *send, const int *scount, const int *sdispl, void *recv,
                 const int *rcount, const int *rdispl, char err[256]);
/* Rank p's n bytes (count[p] on root) into recv + displ[p] on root (MPI_Gatherv); recv, count
 * and displ are read on root only. */
int mc_gatherv(const void *send, int n, void *recv, const int *count, const int *displ, int root,
               char err[256]);

#endif
