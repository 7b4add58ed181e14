/* par.c - see par.h. */
#define _POSIX_C_SOURCE 200809L
#include "par.h"

#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "../util/util.h"

#ifdef CLNERF_MPI
#include <mpi.h>
#include <pthread.h>
#include <time.h>
#endif

static int g_rank = 0, g_size = 1;
static uint64_t g_bytes = 0;

int par_built(void) {
#ifdef CLNERF_MPI
    return 1;
#else
    return 0;
#endif
}

int par_rank(void) { return g_rank; }
int par_size(void) { return g_size; }
uint64_t par_bytes(void) { return g_bytes; }

void par_share(long n, int r, int k, long *lo, long *hi) {
    if (k < 1) k = 1;
    long q = n / k, rem = n % k;
    *lo = (long)r * q + (r < rem ? r : rem);
    *hi = *lo + q + (r < rem ? 1 : 0);
}

uint64_t par_hash(uint64_t h, const void *data, size_t bytes) {
    const unsigned char *p = data;
    size_t i = 0;
    /* 8 bytes at a time (fast on image data), then the tail */
    for (; i + 8 <= bytes; i += 8) {
        uint64_t w;
        memcpy(&w, p + i, 8);
        h = (h ^ w) * 0x100000001b3ULL;
        h ^= h >> 29;
    }
    for (; i < bytes; i++) h = (h ^ p[i]) * 0x100000001b3ULL;
    return h;
}

/* ---------------------------------------------------------------------------
 * without MPI: one rank */
#ifndef CLNERF_MPI

int par_init(int *argc, char ***argv) {
    (void)argc; (void)argv;
    const char *s = getenv("OMPI_COMM_WORLD_SIZE");
    if (s && atoi(s) > 1) {
        fprintf(stderr, "clnerf: error: launched by mpirun with %s ranks, but this clnerf was built without MPI "
                        "(rebuild with make MPI=1)\n", s);
        return 1;
    }
    return 0;
}
void par_finalize(void) {}
int par_sum_floats(float *buf, size_t n, const char *what) { (void)buf; (void)n; (void)what; return 0; }
int par_sum_doubles(double *buf, size_t n, const char *what) { (void)buf; (void)n; (void)what; return 0; }
int par_sum_sparse(float *buf, size_t n, const char *what) { (void)buf; (void)n; (void)what; return 0; }
int par_gather_shares(void *buf, size_t item, long n, const char *what) { (void)buf; (void)item; (void)n; (void)what; return 0; }
int par_max_int(int v, const char *what) { (void)what; return v; }
int par_bcast(void *buf, size_t bytes, const char *what) { (void)buf; (void)bytes; (void)what; return 0; }
int par_barrier(const char *what) { (void)what; return 0; }
int par_check_same(uint64_t sum, const char *what) { (void)sum; (void)what; return 0; }
void par_watch(int on) { (void)on; }
void par_abort(int code) { exit(code); }

#else
/* ---------------------------------------------------------------------------
 * with MPI */

static int g_mpi = 0;                 /* MPI_Init done */
static MPI_Comm g_comm = MPI_COMM_WORLD; /* the job: the world, or this MPMD context's ranks (CLNERF_MPI_APPS) */
static atomic_long g_call_ms;          /* monotonic ms when the current blocking call began (0: none) */
static atomic_long g_limit_ms;         /* and how long it may wait */
static const char *volatile g_call_what = "";
static double g_timeout = 60;
static int g_watch = 1;
void par_watch(int on) { g_watch = on; }

static long now_ms(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long)ts.tv_sec * 1000 + ts.tv_nsec / 1000000;
}

static void *watchdog(void *arg) {
    (void)arg;
    for (;;) {
        usleep(250 * 1000);
        long t = atomic_load(&g_call_ms), lim = atomic_load(&g_limit_ms);
        if (t && (now_ms() - t) > lim) {
            char msg[512];
            int n = snprintf(msg, sizeof msg,
                             "clnerf: error: rank %d of %d: no answer from the other ranks for %.0f s in %s "
                             "(a rank died or the connection was lost); stopping (the last checkpoint is kept: "
                             "continue with --resume)\n", g_rank, g_size, lim / 1000.0, g_call_what);
            if (n > 0) { ssize_t w = write(2, msg, (size_t)n < sizeof msg ? (size_t)n : sizeof msg - 1); (void)w; }
            _exit(1);
        }
    }
    return NULL;
}

static void call_begin(const char *what) {
    g_call_what = what ? what : "an MPI call";
    /* an unwatched wait (rank 0 writing a checkpoint) still ends, after 10 x the timeout */
    atomic_store(&g_limit_ms, (long)(g_timeout * 1000) * (g_watch ? 1 : 10));
    atomic_store(&g_call_ms, now_ms());
}
static void call_end(void) { atomic_store(&g_call_ms, 0); }

static int check(int e, const char *what) {
    call_end();
    if (e == MPI_SUCCESS) return 0;
    char s[MPI_MAX_ERROR_STRING];
    int len = 0;
    MPI_Error_string(e, s, &len);
    return cn_err(CN_ERUNTIME, "rank %d of %d: MPI failed in %s: %s (a rank died or the connection was lost)", g_rank,
                  g_size, what, s);
}

int par_init(int *argc, char ***argv) {
    const char *launched = getenv("OMPI_COMM_WORLD_SIZE");
    if (!launched) launched = getenv("PMIX_RANK");
    if (!launched) launched = getenv("PMI_RANK");
    if (!launched) return 0; /* a plain run: one rank, no MPI start-up */
    if (MPI_Init(argc, argv) != MPI_SUCCESS) {
        fprintf(stderr, "clnerf: error: MPI_Init failed\n");
        return 1;
    }
    g_mpi = 1;
    MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
    const char *apps = getenv("CLNERF_MPI_APPS");
    if (apps && *apps && strcmp(apps, "0")) {
        /* `mpirun -x CLNERF_MPI_APPS=1 -n 2 clnerf A : -n 2 clnerf B`: each context is a job of its own */
        int *appnum = NULL, flag = 0, wr = 0;
        MPI_Comm_rank(MPI_COMM_WORLD, &wr);
        if (MPI_Comm_get_attr(MPI_COMM_WORLD, MPI_APPNUM, &appnum, &flag) != MPI_SUCCESS || !flag || !appnum) {
            fprintf(stderr, "clnerf: error: CLNERF_MPI_APPS: this MPI does not say which MPMD context rank %d is in\n", wr);
            return 1;
        }
        if (MPI_Comm_split(MPI_COMM_WORLD, *appnum, wr, &g_comm) != MPI_SUCCESS) {
            fprintf(stderr, "clnerf: error: CLNERF_MPI_APPS: rank %d cannot split the MPMD contexts into jobs\n", wr);
            return 1;
        }
        MPI_Comm_set_errhandler(g_comm, MPI_ERRORS_RETURN);
    }
    MPI_Comm_rank(g_comm, &g_rank);
    MPI_Comm_size(g_comm, &g_size);
    const char *t = getenv("CLNERF_MPI_TIMEOUT");
    if (t && atof(t) > 0) g_timeout = atof(t);
    pthread_t th;
    if (g_size > 1 && pthread_create(&th, NULL, watchdog, NULL) == 0) pthread_detach(th);
    if (g_rank > 0 && !getenv("CLNERF_MPI_ALL_STDOUT")) {
        if (!freopen("/dev/null", "w", stdout)) fprintf(stderr, "clnerf: rank %d: cannot silence stdout\n", g_rank);
    }
    return 0;
}

void par_finalize(void) {
    if (!g_mpi) return;
    fflush(stdout);
    MPI_Finalize(); /* not watched: a rank may finish before the others */
    g_mpi = 0;
}

#define CHUNK ((size_t)1 << 26) /* elements per message (under INT_MAX bytes for doubles) */

static int sum_typed(void *buf, size_t n, size_t esz, MPI_Datatype ty, const char *what) {
    if (g_size <= 1) return 0;
    int rc = 0;
    unsigned char *b = buf;
    if (g_rank == 0) {
        void *tmp = cn_malloc((n < CHUNK ? n : CHUNK) * esz + 1);
        for (size_t o = 0; o < n && !rc; o += CHUNK) {
            size_t m = n - o < CHUNK ? n - o : CHUNK;
            for (int r = 1; r < g_size && !rc; r++) {
                call_begin(what);
                if ((rc = check(MPI_Recv(tmp, (int)m, ty, r, 17, g_comm, MPI_STATUS_IGNORE), what)) != 0) break;
                g_bytes += m * esz;
                if (esz == 4) {
                    float *d = (float *)(b + o * esz);
                    const float *s = tmp;
                    for (size_t i = 0; i < m; i++) d[i] += s[i];
                } else {
                    double *d = (double *)(b + o * esz);
                    const double *s = tmp;
                    for (size_t i = 0; i < m; i++) d[i] += s[i];
                }
            }
        }
        free(tmp);
    } else {
        for (size_t o = 0; o < n && !rc; o += CHUNK) {
            size_t m = n - o < CHUNK ? n - o : CHUNK;
            call_begin(what);
            rc = check(MPI_Send(b + o * esz, (int)m, ty, 0, 17, g_comm), what);
            g_bytes += m * esz;
        }
    }
    if (rc) return rc;
    return par_bcast(buf, n * esz, what);
}

int par_sum_floats(float *buf, size_t n, const char *what) { return sum_typed(buf, n, 4, MPI_FLOAT, what); }
int par_sum_doubles(double *buf, size_t n, const char *what) { return sum_typed(buf, n, 8, MPI_DOUBLE, what); }

/* The non-zeros of buf as (index, value) pairs: returns their count. */
static size_t compact(const float *buf, size_t n, uint32_t *idx, float *val) {
    size_t k = 0;
    for (size_t i = 0; i < n; i++)
        if (buf[i] != 0.0f) { idx[k] = (uint32_t)i; val[k] = buf[i]; k++; }
    return k;
}

/* k non-zeros of the n-vector buf as (index, value) pairs, or the dense vector when
 * that is smaller (more than n/2 non-zeros): the count goes first and says which. */
static int send_pairs(const float *buf, size_t n, const uint32_t *idx, const float *val, size_t k, int to,
                      const char *what) {
    unsigned long long kk = k;
    int dense = k > n / 2;
    call_begin(what);
    int rc = check(MPI_Send(&kk, 1, MPI_UNSIGNED_LONG_LONG, to, 18, g_comm), what);
    size_t len = dense ? n : k;
    for (size_t o = 0; !rc && o < len; o += CHUNK) {
        size_t m = len - o < CHUNK ? len - o : CHUNK;
        call_begin(what);
        if (dense) { rc = check(MPI_Send(buf + o, (int)m, MPI_FLOAT, to, 21, g_comm), what); continue; }
        rc = check(MPI_Send(idx + o, (int)m, MPI_UINT32_T, to, 19, g_comm), what);
        call_begin(what);
        if (!rc) rc = check(MPI_Send(val + o, (int)m, MPI_FLOAT, to, 20, g_comm), what);
    }
    g_bytes += 8 + (dense ? n * 4 : k * 8);
    return rc;
}

/* The other end: pairs into idx/val (*k of them), or a dense vector into val (*k = n,
 * *dense = 1). */
static int recv_pairs(uint32_t *idx, float *val, size_t n, size_t *k, int *dense, int from, const char *what) {
    unsigned long long kk = 0;
    call_begin(what);
    int rc = check(MPI_Recv(&kk, 1, MPI_UNSIGNED_LONG_LONG, from, 18, g_comm, MPI_STATUS_IGNORE), what);
    if (rc) return rc;
    if (kk > n) return cn_err(CN_ERUNTIME, "rank %d: %s: rank %d sent %llu entries for %zu", g_rank, what, from, kk, n);
    *dense = kk > n / 2;
    size_t len = *dense ? n : (size_t)kk;
    for (size_t o = 0; !rc && o < len; o += CHUNK) {
        size_t m = len - o < CHUNK ? len - o : CHUNK;
        call_begin(what);
        if (*dense) { rc = check(MPI_Recv(val + o, (int)m, MPI_FLOAT, from, 21, g_comm, MPI_STATUS_IGNORE), what); continue; }
        rc = check(MPI_Recv(idx + o, (int)m, MPI_UINT32_T, from, 19, g_comm, MPI_STATUS_IGNORE), what);
        call_begin(what);
        if (!rc) rc = check(MPI_Recv(val + o, (int)m, MPI_FLOAT, from, 20, g_comm, MPI_STATUS_IGNORE), what);
    }
    g_bytes += 8 + len * (*dense ? 4 : 8);
    *k = len;
    return rc;
}

int par_sum_sparse(float *buf, size_t n, const char *what) {
    if (g_size <= 1) return 0;
    if (n > UINT32_MAX) return cn_err(CN_ERUNTIME, "%s: %zu entries exceed 32-bit indices", what, n);
    uint32_t *idx = cn_malloc(n * sizeof *idx + 4);
    float *val = cn_malloc(n * sizeof *val + 4);
    size_t k = 0;
    int rc = 0, dense = 0;
    if (g_rank == 0) {
        for (int r = 1; r < g_size && !rc; r++) { /* rank order: ((b0 + b1) + b2) ... as the dense sum */
            if ((rc = recv_pairs(idx, val, n, &k, &dense, r, what)) != 0) break;
            if (dense) for (size_t j = 0; j < n; j++) buf[j] += val[j];
            else for (size_t j = 0; j < k; j++) buf[idx[j]] += val[j];
        }
        k = compact(buf, n, idx, val);
        for (int r = 1; r < g_size && !rc; r++) rc = send_pairs(buf, n, idx, val, k, r, what);
    } else {
        k = compact(buf, n, idx, val);
        rc = send_pairs(buf, n, idx, val, k, 0, what);
        if (!rc) rc = recv_pairs(idx, val, n, &k, &dense, 0, what);
        if (!rc && dense) {
            memcpy(buf, val, n * sizeof *buf);
        } else if (!rc) {
            memset(buf, 0, n * sizeof *buf);
            for (size_t j = 0; j < k; j++) buf[idx[j]] = val[j];
        }
    }
    free(idx);
    free(val);
    return rc;
}

int par_gather_shares(void *buf, size_t item, long n, const char *what) {
    if (g_size <= 1 || n <= 0) return 0;
    unsigned char *b = buf;
    const size_t step = (size_t)1 << 30; /* bytes per message */
    int rc = 0;
    long lo, hi;
    for (int r = 1; r < g_size && !rc; r++) {
        if (g_rank != 0 && g_rank != r) continue;
        par_share(n, r, g_size, &lo, &hi);
        size_t off = (size_t)lo * item, bytes = (size_t)(hi - lo) * item;
        for (size_t o = 0; o < bytes && !rc; o += step) {
            size_t m = bytes - o < step ? bytes - o : step;
            call_begin(what);
            if (g_rank == 0) rc = check(MPI_Recv(b + off + o, (int)m, MPI_BYTE, r, 22, g_comm, MPI_STATUS_IGNORE), what);
            else rc = check(MPI_Send(b + off + o, (int)m, MPI_BYTE, 0, 22, g_comm), what);
            g_bytes += m;
        }
    }
    if (rc) return rc;
    return par_bcast(buf, (size_t)n * item, what);
}

int par_max_int(int v, const char *what) {
    if (g_size <= 1) return v;
    int out = v;
    call_begin(what);
    if (check(MPI_Allreduce(&v, &out, 1, MPI_INT, MPI_MAX, g_comm), what) != 0) {
        cn_report();
        par_abort(CN_ERUNTIME);
    }
    g_bytes += 2 * sizeof v;
    return out;
}

int par_bcast(void *buf, size_t bytes, const char *what) {
    if (g_size <= 1) return 0;
    unsigned char *b = buf;
    for (size_t o = 0; o < bytes; o += (size_t)1 << 30) {
        size_t m = bytes - o < ((size_t)1 << 30) ? bytes - o : ((size_t)1 << 30);
        call_begin(what);
        int rc = check(MPI_Bcast(b + o, (int)m, MPI_BYTE, 0, g_comm), what);
        if (rc) return rc;
        g_bytes += g_rank == 0 ? m * (size_t)(g_size - 1) : m; /* a flat tree's count at the root */
    }
    return 0;
}

int par_barrier(const char *what) {
    if (g_size <= 1) return 0;
    call_begin(what);
    return check(MPI_Barrier(g_comm), what);
}

int par_check_same(uint64_t sum, const char *what) {
    if (g_size <= 1) return 0;
    unsigned long long mine = sum, *all = g_rank == 0 ? cn_calloc((size_t)g_size, sizeof *all) : NULL;
    call_begin(what);
    int rc = check(MPI_Gather(&mine, 1, MPI_UNSIGNED_LONG_LONG, all, 1, MPI_UNSIGNED_LONG_LONG, 0, g_comm), what);
    if (rc) { free(all); return rc; }
    char bad[256] = "";
    int nbad = 0;
    if (g_rank == 0) {
        size_t len = 0;
        for (int r = 1; r < g_size; r++)
            if (all[r] != all[0]) {
                nbad++;
                if (len < sizeof bad - 16) len += (size_t)snprintf(bad + len, sizeof bad - len, "%s%d", len ? ", " : "", r);
            }
    }
    free(all);
    if ((rc = par_bcast(&nbad, sizeof nbad, what)) != 0) return rc;
    if (!nbad) return 0;
    if (g_rank == 0)
        return cn_err(CN_EINPUT, "mpirun: the %s of rank%s %s differs from rank 0's: every rank must run the same "
                                 "clnerf with the same config and scene", what, nbad > 1 ? "s" : "", bad);
    return cn_err(CN_EINPUT, "mpirun: rank %d: the %s differs from rank 0's (reported by rank 0)", g_rank, what);
}

void par_abort(int code) {
    fflush(stdout);
    fflush(stderr);
    if (g_mpi && g_size > 1) MPI_Abort(g_comm, code);
    exit(code);
}

#endif
