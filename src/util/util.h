/* util.h - errors, allocation, timing, files and the counter-based RNG shared by
 * the host, the plain-C kernel references and the kernels (kernels/common.clh
 * implements the same hash bit for bit). */
#ifndef CLNERF_UTIL_H
#define CLNERF_UTIL_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#ifdef __cplusplus
#define _Noreturn [[noreturn]]
extern "C" {
#endif

/* Exit codes used everywhere. */
enum { CN_OK = 0, CN_ERUNTIME = 1, CN_EINPUT = 2 };

/* ---------------------------------------------------------------------------
 * Errors. Library code never exits on bad input: it records a one-line message
 * with cn_err() and returns the exit code (CN_EINPUT or CN_ERUNTIME) so callers
 * (commands, tests) decide. cn_die() is for the command layer and for
 * unrecoverable runtime failures (allocation, OpenCL). */
int cn_err(int code, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
const char *cn_errmsg(void);
void cn_errclear(void);
/* Prints "clnerf: error: <msg>" to stderr. */
void cn_report(void);
_Noreturn void cn_die(int code, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
/* Prints the recorded error and exits with its code. */
_Noreturn void cn_die_last(int code);

#define CN_ASSERT(c)                                                                    \
    do {                                                                                \
        if (!(c)) cn_die(CN_ERUNTIME, "internal assertion '%s' failed at %s:%d", #c, __FILE__, \
                         __LINE__);                                                     \
    } while (0)

void *cn_malloc_at(size_t n, const char *file, int line);
void *cn_calloc_at(size_t n, size_t sz, const char *file, int line);
void *cn_realloc_at(void *p, size_t n, const char *file, int line);
#define cn_malloc(n) cn_malloc_at((n), __FILE__, __LINE__)
#define cn_calloc(n, s) cn_calloc_at((n), (s), __FILE__, __LINE__)
#define cn_realloc(p, n) cn_realloc_at((p), (n), __FILE__, __LINE__)
char *cn_strdup(const char *s);

/* ---------------------------------------------------------------------------
 * Time. */
double cn_now(void); /* monotonic seconds */

/* ---------------------------------------------------------------------------
 * Files. */
/* Reads a whole file; returns NULL and records an error (CN_EINPUT) naming the path. */
char *cn_read_file(const char *path, size_t *len);
/* Writes atomically: PATH.tmp.<pid>, fsync, rename, fsync of the directory.
 * Returns 0 or CN_ERUNTIME with a recorded error; the old file is untouched on failure. */
int cn_write_atomic(const char *path, const void *data, size_t len);
/* Same, but the content is produced by a callback writing to a FILE*. */
int cn_write_atomic_fn(const char *path, int (*fn)(FILE *f, void *arg), void *arg);
int cn_file_exists(const char *path);
int cn_is_dir(const char *path);
/* mkdir -p; returns 0 or CN_ERUNTIME. */
int cn_mkdirs(const char *path);
/* Joins a and b with '/', into buf of size n. */
const char *cn_path_join(char *buf, size_t n, const char *a, const char *b);

/* ---------------------------------------------------------------------------
 * Counter-based RNG (same definition as kernels/common.clh). A value depends only
 * on (seed, stream, index), so results never depend on launch order. */
static inline uint32_t cn_hash32(uint32_t x) {
    x ^= x >> 16; x *= 0x7feb352dU;
    x ^= x >> 15; x *= 0x846ca68bU;
    x ^= x >> 16;
    return x;
}
static inline uint32_t cn_rng_u32(uint32_t seed, uint32_t stream, uint32_t idx) {
    return cn_hash32(idx ^ cn_hash32(stream ^ cn_hash32(seed + 0x9e3779b9U)));
}
/* Uniform in [0, 1): 24 high bits. */
static inline float cn_rng_uniform(uint32_t seed, uint32_t stream, uint32_t idx) {
    return (float)(cn_rng_u32(seed, stream, idx) >> 8) * (1.0f / 16777216.0f);
}

#ifdef __cplusplus
}
#undef _Noreturn
#endif
#endif
