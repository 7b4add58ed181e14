/* par.h - the thin layer between clnerf and MPI (data-parallel training, views split
 * over ranks). Everything else calls these; built without MPI (make MPI=0) they are a
 * single rank. MPI is started only when the process runs under an MPI launcher
 * (mpirun sets OMPI_COMM_WORLD_SIZE / PMIX_RANK / PMI_RANK), so a plain `clnerf ...`
 * never pays MPI's start-up.
 *
 * Every reduction here has a fixed order (rank 0 receives the ranks' vectors in rank
 * order and sums them left to right, then broadcasts), so results are bit-identical
 * from run to run for a given number of ranks. Blocking calls are watched: when one
 * waits longer than CLNERF_MPI_TIMEOUT seconds (default 25) for the other ranks (a rank
 * died, a connection was lost), the process prints which call and exits 1 (Open MPI's
 * mpirun itself ends the job within seconds when a rank is killed; the watchdog is for
 * what it does not see). Default 60 s: a rank may legitimately wait for a slower one.
 *
 * With CLNERF_MPI_APPS=1 each MPMD context of one mpirun is a job of its own
 * (`mpirun -x CLNERF_MPI_APPS=1 -n 2 clnerf train A : -n 2 clnerf train B`: two 2-rank
 * trainings sharing one allocation; par_rank/par_size are then within the context). */
#ifndef CLNERF_PAR_H
#define CLNERF_PAR_H

#include <stddef.h>
#include <stdint.h>

/* Starts MPI when launched by mpirun (no-op otherwise); ranks > 0 send stdout to
 * /dev/null (rank 0 prints for the job). Returns 0, or 1 with a message. */
int par_init(int *argc, char ***argv);
void par_finalize(void);
int par_rank(void);
int par_size(void);
/* 1 when this build has MPI. */
int par_built(void);

/* buf[0..n) = the sum over ranks of every rank's buf, in rank order (bit-stable). */
int par_sum_floats(float *buf, size_t n, const char *what);
int par_sum_doubles(double *buf, size_t n, const char *what);
/* The same sum for a mostly-zero vector: only the non-zero entries travel (index and
 * value, 8 bytes each; the dense vector when over half are non-zero), rank 0 adds them in
 * rank order into its own vector and sends back the non-zeros of the sum. The result
 * equals par_sum_floats' bit for bit. */
int par_sum_sparse(float *buf, size_t n, const char *what);
/* buf holds n items of `item` bytes, rank r having filled its share par_share(n, r, K)
 * of them; afterwards every rank's buf holds every rank's items (rank 0 receives the
 * shares in rank order and broadcasts the whole). */
int par_gather_shares(void *buf, size_t item, long n, const char *what);
/* The largest of the ranks' values (every rank gets it; exact, order-free). */
int par_max_int(int v, const char *what);
/* Rank 0's bytes to every rank. */
int par_bcast(void *buf, size_t bytes, const char *what);
int par_barrier(const char *what);
/* Gathers every rank's 64-bit checksum of `what` on rank 0 and compares them with
 * rank 0's; on a mismatch every rank returns CN_EINPUT and rank 0 reports which ranks
 * differ. */
int par_check_same(uint64_t sum, const char *what);
/* Watch the blocking calls that follow with the timeout (1, the default) or loosely (0:
 * 10 x the timeout, for a wait of unknown length such as ranks waiting while rank 0 writes
 * a checkpoint). */
void par_watch(int on);
/* Ends the whole job now (after a fatal error on one rank). */
void par_abort(int code);

/* Bytes this rank sent + received through the par_* calls since start. */
uint64_t par_bytes(void);

/* The share of n items [*lo, *hi) of rank r of k (contiguous, in rank order, sizes
 * differing by at most one). */
void par_share(long n, int r, int k, long *lo, long *hi);

/* 64-bit FNV-1a style checksum, to chain: h = par_hash(h, data, bytes). */
uint64_t par_hash(uint64_t h, const void *data, size_t bytes);
#define PAR_HASH_INIT 0xcbf29ce484222325ULL

#endif
