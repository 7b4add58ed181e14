/* clx.h - the OpenCL layer: device discovery and choice, programs built from the
 * embedded kernels/ sources, buffers, launches, and CL_CHECK. */
#ifndef CLNERF_CLX_H
#define CLNERF_CLX_H

#define CL_TARGET_OPENCL_VERSION 120
#include <CL/cl.h>
#include <stddef.h>
#include <stdio.h>

typedef struct ClxProg {
    char file[64];
    char opts[512];
    cl_program prog;
} ClxProg;

typedef struct ClxKern {
    cl_program prog;
    char name[64];
    cl_kernel k;
    size_t wg_max;   /* CL_KERNEL_WORK_GROUP_SIZE on this device (what a launch may use) */
    size_t reqd[3];  /* CL_KERNEL_COMPILE_WORK_GROUP_SIZE (reqd_work_group_size), 0s when none */
    cl_ulong lmem;   /* CL_KERNEL_LOCAL_MEM_SIZE: its __local arrays */
} ClxKern;

typedef struct Clx {
    cl_platform_id platform;
    cl_device_id device;
    cl_context ctx;
    cl_command_queue q;
    int pidx, didx;
    char name[256], platform_name[256], version[128];
    cl_device_type type;
    int clc_major, clc_minor; /* device OpenCL C version */
    cl_ulong global_mem, max_alloc, local_mem;
    size_t max_wg;
    size_t max_items[3]; /* CL_DEVICE_MAX_WORK_ITEM_SIZES */
    cl_uint compute_units;
    cl_uint native_vec_float; /* CL_DEVICE_NATIVE_VECTOR_WIDTH_FLOAT: 16 on AVX-512 PoCL, 8 on AVX2 */
    int is_cpu, is_oclgrind;
    ClxProg progs[64];
    int nprogs;
    int kb_hits, kb_stores; /* programs built from the disk cache's binaries / compiled and stored there */
    ClxKern kerns[256];
    int nkerns;
    size_t bytes_alloc; /* live device bytes allocated through clx_alloc */
    cl_mem *deferred;   /* Oclgrind only: buffers released at close (it mis-tracks reused buffer ids) */
    int ndeferred, capdeferred;
} Clx;

const char *clx_errname(cl_int err);

/* Checks an OpenCL call; on failure prints the call, the error name and file:line,
 * with a hint, and exits 1. */
void clx_fail(cl_int err, const char *call, const char *file, int line);
#define CL_CHECK(call)                                                  \
    do {                                                                \
        cl_int clx_err_ = (call);                                       \
        if (clx_err_ != CL_SUCCESS) clx_fail(clx_err_, #call, __FILE__, __LINE__); \
    } while (0)
/* For calls that return the object and report through a pointer. */
#define CL_CHECK_ERR(err, what)                                         \
    do {                                                                \
        if ((err) != CL_SUCCESS) clx_fail((err), (what), __FILE__, __LINE__); \
    } while (0)

/* Prints every platform and device. Returns 0, or CN_EINPUT when there is none. */
int clx_list(FILE *out);

/* Opens a device chosen by spec: NULL/""/"auto" (a GPU if any, else the CPU),
 * "cpu", "gpu", "accelerator", "P:D", a plain index N over all platforms, or part
 * (case-insensitive) of a platform's name or version ("Intel", "PoCL": its first device)
 * or else of a device's name ("pthread"). Returns 0, or CN_EINPUT with a recorded error. */
int clx_open(Clx *c, const char *spec);
void clx_close(Clx *c);

/* The default OpenCL C build options for this device (-cl-std=..., tunables). */
const char *clx_default_opts(const Clx *c);

/* Builds (once; cached by file and options) the program kernels/<file> with
 * kernels/common.clh prepended; from the device binary cached on disk when there is
 * one for the same device, driver, options and source ($CLNERF_CACHE_DIR, else
 * $XDG_CACHE_HOME/clnerf/kernels or ~/.cache/clnerf/kernels; CLNERF_CACHE_DIR=0: off;
 * never under Oclgrind). On a build failure prints the file name and the
 * device's build log and exits 1. */
cl_program clx_program(Clx *c, const char *file, const char *opts);
/* Same, but returns NULL and records the error (message + build log) instead of exiting. */
cl_program clx_program_try(Clx *c, const char *file, const char *opts);
/* A kernel from a program (cached). */
cl_kernel clx_kernel(Clx *c, const char *file, const char *name, const char *opts);

/* Source text of a kernel file: embedded, or from $CLNERF_KERNEL_DIR. NULL if absent. */
const char *clx_source(const char *file, char **owned);
/* Names of the embedded kernel files (NULL-terminated). */
const char *const *clx_source_names(void);

/* Buffers. clx_alloc checks the device limits and says what to change. */
cl_mem clx_alloc(Clx *c, size_t bytes);
cl_mem clx_alloc_copy(Clx *c, const void *host, size_t bytes);
void clx_free(Clx *c, cl_mem m);
void clx_write(Clx *c, cl_mem m, const void *host, size_t bytes);
void clx_write_at(Clx *c, cl_mem m, size_t offset, const void *host, size_t bytes);
void clx_read(Clx *c, cl_mem m, void *host, size_t bytes);
void clx_read_at(Clx *c, cl_mem m, size_t offset, void *host, size_t bytes);
void clx_fill0(Clx *c, cl_mem m, size_t bytes);
void clx_copy(Clx *c, cl_mem dst, cl_mem src, size_t bytes);
/* Device-to-device copy of a region (offsets in bytes). */
void clx_copy_region(Clx *c, cl_mem dst, size_t dst_off, cl_mem src, size_t src_off, size_t bytes);

/* What clnerf's kernels need beyond OpenCL 1.2's minimums (which promise work-groups
 * of 1 work-item): work-groups of CLX_NEED_WG work-items, CLX_NEED_ITEMS0/1/2 along each
 * dimension (splat_blend 256 x 1 with one pixel a work-item, mlp_transpose 16 x 16,
 * lpips' convolution 1 x 1 x 8),
 * and CLX_NEED_LMEM bytes of local memory (the most any kernel holds, with room). clx_open
 * refuses a device that offers less, in one line. */
#define CLX_NEED_WG 256
#define CLX_NEED_ITEMS0 256
#define CLX_NEED_ITEMS1 16
#define CLX_NEED_ITEMS2 8
#define CLX_NEED_LMEM 16384
/* The one-line reason a device cannot run clnerf's kernels into buf; 0 when it can. */
int clx_device_short(const Clx *c, char *buf, size_t n);

/* The largest work-group k runs with on this device (CL_KERNEL_WORK_GROUP_SIZE, which
 * may be below the device's CL_DEVICE_MAX_WORK_GROUP_SIZE: registers, local memory). */
size_t clx_kernel_wg(Clx *c, cl_kernel k);

/* Launch: global sizes are rounded up to a multiple of local (kernels guard with
 * if (i < n)); local may be NULL. A local size that the kernel cannot run with on this
 * device (beyond CL_KERNEL_WORK_GROUP_SIZE or CL_DEVICE_MAX_WORK_ITEM_SIZES, not its
 * reqd_work_group_size) or a kernel whose local memory exceeds the device's is a
 * one-line runtime error naming the kernel and both sizes (exit 1). */
void clx_run(Clx *c, cl_kernel k, cl_uint dim, const size_t *global, const size_t *local);
void clx_run1(Clx *c, cl_kernel k, size_t n, size_t local);
void clx_finish(Clx *c);

#define CLX_ARG(k, i, v) CL_CHECK(clSetKernelArg((k), (i), sizeof(v), &(v)))
#define CLX_LOCAL(k, i, bytes) CL_CHECK(clSetKernelArg((k), (i), (bytes), NULL))

#endif
