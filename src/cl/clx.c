/* clx.c - OpenCL device discovery, choice, program build, buffers and launches. */
#define _POSIX_C_SOURCE 200809L
#include "clx.h"

#include <ctype.h>
#include <stdlib.h>
#include <string.h>

#include "../util/util.h"

// ----------------------------------------------------------------------------
// errors

const char *clx_errname(cl_int e) {
    switch (e) {
#define E(x) case x: return #x;
        E(CL_SUCCESS) E(CL_DEVICE_NOT_FOUND) E(CL_DEVICE_NOT_AVAILABLE) E(CL_COMPILER_NOT_AVAILABLE)
        E(CL_MEM_OBJECT_ALLOCATION_FAILURE) E(CL_OUT_OF_RESOURCES) E(CL_OUT_OF_HOST_MEMORY)
        E(CL_PROFILING_INFO_NOT_AVAILABLE) E(CL_MEM_COPY_OVERLAP) E(CL_IMAGE_FORMAT_MISMATCH)
        E(CL_IMAGE_FORMAT_NOT_SUPPORTED) E(CL_BUILD_PROGRAM_FAILURE) E(CL_MAP_FAILURE)
        E(CL_MISALIGNED_SUB_BUFFER_OFFSET) E(CL_EXEC_STATUS_ERROR_FOR_EVENTS_IN_WAIT_LIST)
        E(CL_COMPILE_PROGRAM_FAILURE) E(CL_LINKER_NOT_AVAILABLE) E(CL_LINK_PROGRAM_FAILURE)
        E(CL_DEVICE_PARTITION_FAILED) E(CL_KERNEL_ARG_INFO_NOT_AVAILABLE) E(CL_INVALID_VALUE)
        E(CL_INVALID_DEVICE_TYPE) E(CL_INVALID_PLATFORM) E(CL_INVALID_DEVICE) E(CL_INVALID_CONTEXT)
        E(CL_INVALID_QUEUE_PROPERTIES) E(CL_INVALID_COMMAND_QUEUE) E(CL_INVALID_HOST_PTR)
        E(CL_INVALID_MEM_OBJECT) E(CL_INVALID_IMAGE_FORMAT_DESCRIPTOR) E(CL_INVALID_IMAGE_SIZE)
        E(CL_INVALID_SAMPLER) E(CL_INVALID_BINARY) E(CL_INVALID_BUILD_OPTIONS) E(CL_INVALID_PROGRAM)
        E(CL_INVALID_PROGRAM_EXECUTABLE) E(CL_INVALID_KERNEL_NAME) E(CL_INVALID_KERNEL_DEFINITION)
        E(CL_INVALID_KERNEL) E(CL_INVALID_ARG_INDEX) E(CL_INVALID_ARG_VALUE) E(CL_INVALID_ARG_SIZE)
        E(CL_INVALID_KERNEL_ARGS) E(CL_INVALID_WORK_DIMENSION) E(CL_INVALID_WORK_GROUP_SIZE)
        E(CL_INVALID_WORK_ITEM_SIZE) E(CL_INVALID_GLOBAL_OFFSET) E(CL_INVALID_EVENT_WAIT_LIST)
        E(CL_INVALID_EVENT) E(CL_INVALID_OPERATION) E(CL_INVALID_GL_OBJECT) E(CL_INVALID_BUFFER_SIZE)
        E(CL_INVALID_MIP_LEVEL) E(CL_INVALID_GLOBAL_WORK_SIZE) E(CL_INVALID_PROPERTY)
        E(CL_INVALID_IMAGE_DESCRIPTOR) E(CL_INVALID_COMPILER_OPTIONS) E(CL_INVALID_LINKER_OPTIONS)
        E(CL_INVALID_DEVICE_PARTITION_COUNT)
#undef E
    case -1001: return "CL_PLATFORM_NOT_FOUND_KHR";
    default: return "CL_UNKNOWN_ERROR";
    }
}

void clx_fail(cl_int err, const char *call, const char *file, int line) {
    const char *hint = "";
    if (err == CL_OUT_OF_RESOURCES || err == CL_MEM_OBJECT_ALLOCATION_FAILURE || err == CL_OUT_OF_HOST_MEMORY ||
        err == CL_INVALID_BUFFER_SIZE)
        hint = " (the device ran out of memory or resources: use a smaller --chunk/--netchunk or N_rand, or another --device)";
    else if (err == CL_DEVICE_NOT_AVAILABLE || err == CL_INVALID_COMMAND_QUEUE || err == CL_INVALID_CONTEXT)
        hint = " (the device is unavailable: check it with 'clnerf devices' or choose another --device)";
    cn_die(CN_ERUNTIME, "OpenCL call %s failed: %s (%d) at %s:%d%s", call, clx_errname(err), (int)err, file, line, hint);
}

/* Fault injection for tests (tests/test_device_failures.c), inert unless set:
 * CLNERF_FAULT=KIND[:N] makes the N-th (default first) call of that kind fail as the
 * device would: alloc (clCreateBuffer: CL_MEM_OBJECT_ALLOCATION_FAILURE), launch
 * (CL_OUT_OF_RESOURCES), build (CL_BUILD_PROGRAM_FAILURE), device (a launch on a
 * device that went away: CL_DEVICE_NOT_AVAILABLE), wgsize (the N-th kernel made runs
 * with work-groups of 1 work-item only, as CL_KERNEL_WORK_GROUP_SIZE may say on a GPU),
 * maxwg (the device opened offers work-groups of 64 work-items). */
static int clx_fault(const char *kind) {
    static const char *e;
    static long seen, at;
    if (!e) { /* read once: this sits on the launch path */
        e = getenv("CLNERF_FAULT");
        if (!e) e = "";
        const char *colon = strchr(e, ':');
        at = colon ? atol(colon + 1) : 1;
    }
    size_t n = strlen(kind);
    if (!e[0] || strncmp(e, kind, n) != 0 || (e[n] && e[n] != ':')) return 0;
    return ++seen == at;
}

// ----------------------------------------------------------------------------
// discovery

#define MAXP 16
#define MAXD 32

static int get_platforms(cl_platform_id *ps, cl_uint *np) {
    cl_int e = clGetPlatformIDs(MAXP, ps, np);
    if (e == -1001 /* CL_PLATFORM_NOT_FOUND_KHR */ || (e == CL_SUCCESS && *np == 0)) {
        *np = 0;
        return cn_err(CN_EINPUT,
                      "no OpenCL platform found: install an OpenCL driver, for the CPU the Debian package "
                      "pocl-opencl-icd (make deps does this)");
    }
    if (e != CL_SUCCESS) return cn_err(CN_EINPUT, "clGetPlatformIDs failed: %s", clx_errname(e));
    return 0;
}

static const char *type_name(cl_device_type t) {
    if (t & CL_DEVICE_TYPE_GPU) return "GPU";
    if (t & CL_DEVICE_TYPE_CPU) return "CPU";
    if (t & CL_DEVICE_TYPE_ACCELERATOR) return "accelerator";
    return "other";
}

static void dev_str(cl_device_id d, cl_device_info what, char *buf, size_t n) {
    buf[0] = 0;
    if (clGetDeviceInfo(d, what, n, buf, NULL) != CL_SUCCESS) snprintf(buf, n, "?");
}

int clx_list(FILE *out) {
    cl_platform_id ps[MAXP];
    cl_uint np = 0;
    int rc = get_platforms(ps, &np);
    if (rc) return rc;
    for (cl_uint p = 0; p < np; p++) {
        char pname[256], pver[256];
        clGetPlatformInfo(ps[p], CL_PLATFORM_NAME, sizeof pname, pname, NULL);
        clGetPlatformInfo(ps[p], CL_PLATFORM_VERSION, sizeof pver, pver, NULL);
        fprintf(out, "platform %u: %s (%s)\n", p, pname, pver);
        cl_device_id ds[MAXD];
        cl_uint nd = 0;
        if (clGetDeviceIDs(ps[p], CL_DEVICE_TYPE_ALL, MAXD, ds, &nd) != CL_SUCCESS) nd = 0;
        if (nd == 0) fprintf(out, "  (no devices)\n");
        for (cl_uint d = 0; d < nd; d++) {
            char name[256], clc[128];
            cl_device_type t = 0;
            cl_uint cu = 0;
            cl_ulong gm = 0;
            dev_str(ds[d], CL_DEVICE_NAME, name, sizeof name);
            dev_str(ds[d], CL_DEVICE_OPENCL_C_VERSION, clc, sizeof clc);
            clGetDeviceInfo(ds[d], CL_DEVICE_TYPE, sizeof t, &t, NULL);
            clGetDeviceInfo(ds[d], CL_DEVICE_MAX_COMPUTE_UNITS, sizeof cu, &cu, NULL);
            clGetDeviceInfo(ds[d], CL_DEVICE_GLOBAL_MEM_SIZE, sizeof gm, &gm, NULL);
            fprintf(out, "  device %u:%u  %s\n", p, d, name);
            fprintf(out, "    type %s, %u compute units, %.1f GiB global memory, %s\n", type_name(t), cu,
                    (double)gm / (1024.0 * 1024.0 * 1024.0), clc);
        }
    }
    return 0;
}

static int ci_contains(const char *hay, const char *needle) {
    size_t n = strlen(needle);
    for (const char *h = hay; *h; h++) {
        size_t i = 0;
        while (i < n && h[i] && tolower((unsigned char)h[i]) == tolower((unsigned char)needle[i])) i++;
        if (i == n) return 1;
    }
    return n == 0;
}

int clx_open(Clx *c, const char *spec) {
    memset(c, 0, sizeof *c);
    cl_platform_id ps[MAXP];
    cl_uint np = 0;
    int rc = get_platforms(ps, &np);
    if (rc) return rc;
    if (!spec || !spec[0]) spec = "auto";

    int want_p = -1, want_d = -1;
    cl_device_type want_t = 0;
    const char *substr = NULL;
    if (!strcmp(spec, "auto")) want_t = 0;
    else if (!strcmp(spec, "cpu")) want_t = CL_DEVICE_TYPE_CPU;
    else if (!strcmp(spec, "gpu")) want_t = CL_DEVICE_TYPE_GPU;
    else if (!strcmp(spec, "accelerator")) want_t = CL_DEVICE_TYPE_ACCELERATOR;
    else if (sscanf(spec, "%d:%d", &want_p, &want_d) == 2) {
    } else if (strspn(spec, "0123456789") == strlen(spec)) {
        want_p = -2; /* plain index N: the N-th device over all platforms */
        want_d = atoi(spec);
    } else substr = spec;

    int found = 0, first_cpu_p = -1, first_cpu_d = -1, count = 0;
    cl_device_id chosen = 0;
    /* part of a name: a platform's name or version ("Intel", "PoCL", "NVIDIA") picks that
     * platform's first device; else the first device whose name holds it ("pthread") */
    for (cl_uint p = 0; p < np && substr && !found; p++) {
        char pname[256] = "", pver[256] = "";
        clGetPlatformInfo(ps[p], CL_PLATFORM_NAME, sizeof pname, pname, NULL);
        clGetPlatformInfo(ps[p], CL_PLATFORM_VERSION, sizeof pver, pver, NULL);
        pname[sizeof pname - 1] = pver[sizeof pver - 1] = 0;
        if (!ci_contains(pname, substr) && !ci_contains(pver, substr)) continue;
        cl_device_id ds[MAXD];
        cl_uint nd = 0;
        if (clGetDeviceIDs(ps[p], CL_DEVICE_TYPE_ALL, MAXD, ds, &nd) != CL_SUCCESS || nd == 0) continue;
        found = 1; c->pidx = (int)p; c->didx = 0; chosen = ds[0];
    }
    for (cl_uint p = 0; p < np && !found; p++) {
        cl_device_id ds[MAXD];
        cl_uint nd = 0;
        if (clGetDeviceIDs(ps[p], CL_DEVICE_TYPE_ALL, MAXD, ds, &nd) != CL_SUCCESS) nd = 0;
        for (cl_uint d = 0; d < nd && !found; d++, count++) {
            cl_device_type t = 0;
            char name[256];
            clGetDeviceInfo(ds[d], CL_DEVICE_TYPE, sizeof t, &t, NULL);
            dev_str(ds[d], CL_DEVICE_NAME, name, sizeof name);
            int ok = 0;
            if (want_p >= 0) ok = ((int)p == want_p && (int)d == want_d);
            else if (want_p == -2) ok = (count == want_d);
            else if (substr) ok = ci_contains(name, substr);
            else if (want_t) ok = (t & want_t) != 0;
            else {
                ok = (t & CL_DEVICE_TYPE_GPU) != 0;
                if (first_cpu_p < 0) { first_cpu_p = (int)p; first_cpu_d = (int)d; }
            }
            if (ok) { found = 1; c->pidx = (int)p; c->didx = (int)d; chosen = ds[d]; }
        }
    }
    if (!found && !strcmp(spec, "auto") && first_cpu_p >= 0) {
        cl_device_id ds[MAXD];
        cl_uint nd = 0;
        clGetDeviceIDs(ps[first_cpu_p], CL_DEVICE_TYPE_ALL, MAXD, ds, &nd);
        found = 1; c->pidx = first_cpu_p; c->didx = first_cpu_d; chosen = ds[first_cpu_d];
    }
    if (!found)
        return cn_err(CN_EINPUT, "--device '%s': no such OpenCL device (see 'clnerf devices'; use cpu, gpu, accelerator, P:D or part of a device's or platform's name)", spec);

    c->platform = ps[c->pidx];
    c->device = chosen;
    clGetPlatformInfo(c->platform, CL_PLATFORM_NAME, sizeof c->platform_name, c->platform_name, NULL);
    dev_str(chosen, CL_DEVICE_NAME, c->name, sizeof c->name);
    dev_str(chosen, CL_DEVICE_VERSION, c->version, sizeof c->version);
    char clc[128];
    dev_str(chosen, CL_DEVICE_OPENCL_C_VERSION, clc, sizeof clc);
    c->clc_major = 1; c->clc_minor = 0;
    sscanf(clc, "OpenCL C %d.%d", &c->clc_major, &c->clc_minor);
    clGetDeviceInfo(chosen, CL_DEVICE_TYPE, sizeof c->type, &c->type, NULL);
    clGetDeviceInfo(chosen, CL_DEVICE_GLOBAL_MEM_SIZE, sizeof c->global_mem, &c->global_mem, NULL);
    clGetDeviceInfo(chosen, CL_DEVICE_MAX_MEM_ALLOC_SIZE, sizeof c->max_alloc, &c->max_alloc, NULL);
    clGetDeviceInfo(chosen, CL_DEVICE_LOCAL_MEM_SIZE, sizeof c->local_mem, &c->local_mem, NULL);
    clGetDeviceInfo(chosen, CL_DEVICE_MAX_WORK_GROUP_SIZE, sizeof c->max_wg, &c->max_wg, NULL);
    clGetDeviceInfo(chosen, CL_DEVICE_MAX_WORK_ITEM_SIZES, sizeof c->max_items, c->max_items, NULL);
    clGetDeviceInfo(chosen, CL_DEVICE_MAX_COMPUTE_UNITS, sizeof c->compute_units, &c->compute_units, NULL);
    clGetDeviceInfo(chosen, CL_DEVICE_NATIVE_VECTOR_WIDTH_FLOAT, sizeof c->native_vec_float, &c->native_vec_float, NULL);
    c->is_cpu = (c->type & CL_DEVICE_TYPE_CPU) != 0;
    c->is_oclgrind = ci_contains(c->platform_name, "oclgrind");
    if (clx_fault("maxwg")) c->max_wg = 64; /* test hook: a device of small work-groups */
    char why[400];
    if (clx_device_short(c, why, sizeof why)) {
        memset(c, 0, sizeof *c);
        return cn_err(CN_EINPUT, "%s", why);
    }

    cl_int e;
    c->ctx = clCreateContext(NULL, 1, &chosen, NULL, NULL, &e);
    if (e != CL_SUCCESS) return cn_err(CN_EINPUT, "device '%s' cannot be used: clCreateContext failed: %s", c->name, clx_errname(e));
    c->q = clCreateCommandQueue(c->ctx, chosen, 0, &e);
    if (e != CL_SUCCESS) return cn_err(CN_EINPUT, "device '%s' cannot be used: clCreateCommandQueue failed: %s", c->name, clx_errname(e));
    return 0;
}

int clx_device_short(const Clx *c, char *buf, size_t n) {
    static const size_t need_items[3] = {CLX_NEED_ITEMS0, CLX_NEED_ITEMS1, CLX_NEED_ITEMS2};
    const char *what = NULL;
    char have[160] = "";
    if (c->max_wg < CLX_NEED_WG) {
        what = "work-groups";
        snprintf(have, sizeof have, "of at most %zu work-items (CL_DEVICE_MAX_WORK_GROUP_SIZE), clnerf's kernels need %d",
                 c->max_wg, CLX_NEED_WG);
    }
    for (int d = 0; d < 3 && !what; d++)
        if (c->max_items[d] < need_items[d]) {
            what = "work-groups";
            snprintf(have, sizeof have, "of at most %zu x %zu x %zu work-items (CL_DEVICE_MAX_WORK_ITEM_SIZES), clnerf's kernels need %d x %d x %d",
                     c->max_items[0], c->max_items[1], c->max_items[2], CLX_NEED_ITEMS0, CLX_NEED_ITEMS1, CLX_NEED_ITEMS2);
        }
    if (!what && c->local_mem < CLX_NEED_LMEM) {
        what = "local memory";
        snprintf(have, sizeof have, "of %llu bytes (CL_DEVICE_LOCAL_MEM_SIZE), clnerf's kernels need %d",
                 (unsigned long long)c->local_mem, CLX_NEED_LMEM);
    }
    if (!what) return 0;
    snprintf(buf, n, "device '%s' (%s) cannot run clnerf's kernels: its %s are %s (more than OpenCL 1.2 promises; choose another --device, see 'clnerf devices')",
             c->name, c->platform_name, what, have);
    return 1;
}

void clx_close(Clx *c) {
    if (!c->ctx) return;
    clFinish(c->q);
    for (int i = 0; i < c->ndeferred; i++) clReleaseMemObject(c->deferred[i]);
    free(c->deferred);
    for (int i = 0; i < c->nkerns; i++) clReleaseKernel(c->kerns[i].k);
    for (int i = 0; i < c->nprogs; i++) clReleaseProgram(c->progs[i].prog);
    clReleaseCommandQueue(c->q);
    clReleaseContext(c->ctx);
    memset(c, 0, sizeof *c);
}

// ----------------------------------------------------------------------------
// programs

struct EmbeddedKernel { const char *name; const unsigned char *data; unsigned int len; };
extern const struct EmbeddedKernel clnerf_embedded_kernels[];
extern const int clnerf_embedded_kernel_count;

const char *const *clx_source_names(void) {
    static const char *names[128];
    int n = 0;
    for (int i = 0; i < clnerf_embedded_kernel_count && n < 127; i++) names[n++] = clnerf_embedded_kernels[i].name;
    names[n] = NULL;
    return names;
}

const char *clx_source(const char *file, char **owned) {
    *owned = NULL;
    const char *dir = getenv("CLNERF_KERNEL_DIR");
    if (dir && dir[0]) {
        char path[4096];
        cn_path_join(path, sizeof path, dir, file);
        char *s = cn_read_file(path, NULL);
        *owned = s;
        return s;
    }
    for (int i = 0; i < clnerf_embedded_kernel_count; i++) {
        if (!strcmp(clnerf_embedded_kernels[i].name, file)) return (const char *)clnerf_embedded_kernels[i].data;
    }
    cn_err(CN_ERUNTIME, "kernel source '%s' is not embedded in this binary", file);
    return NULL;
}

const char *clx_default_opts(const Clx *c) {
    static char buf[256];
    if (c->clc_major > 1 || (c->clc_major == 1 && c->clc_minor >= 2)) snprintf(buf, sizeof buf, "-cl-std=CL1.2");
    else snprintf(buf, sizeof buf, "-cl-std=CL1.%d", c->clc_minor);
    size_t n = strlen(buf);
    snprintf(buf + n, sizeof buf - n, " -DCN_DEVICE_%s=1", c->is_cpu ? "CPU" : "GPU");
    return buf;
}

// Built programs are kept on disk as the device's binaries (CL_PROGRAM_BINARIES),
// named by a 128-bit hash of everything the build depends on: the platform and
// device names and versions, the driver version, the options and the source text.
// PoCL keeps its own cache, but it preprocesses the source (the OpenCL C headers)
// at every build to find it: about 40 ms a program on a 2-core Zen 3, 6-8 programs
// before a fast-mode view, against 7 ms from a binary. A file that is unreadable,
// truncated, of another key or whose checksum fails, and a binary the device
// rejects, fall back to the source build (which rewrites the file). Off under
// Oclgrind (its reports need the source) and with CLNERF_CACHE_DIR=0.

#define KB_MAGIC "CLNKB01"
#define FNV_OFFSET 1469598103934665603ull
typedef struct KbHead {
    char magic[8];
    uint64_t key[2], len, sum;
} KbHead;

static uint64_t fnv64(uint64_t h, const void *p, size_t n) {
    const unsigned char *b = p;
    for (size_t i = 0; i < n; i++) h = (h ^ b[i]) * 1099511628211ull;
    return h;
}

/* Adds a string and its length (so that no two splits of the text hash alike). */
static void key_add(uint64_t key[2], const char *s) {
    uint64_t n = strlen(s);
    for (int i = 0; i < 2; i++) key[i] = fnv64(fnv64(key[i], &n, sizeof n), s, n);
}

/* The cache directory into buf; 0 when caching is off. */
static int kb_dir(const Clx *c, char *buf, size_t n) {
    if (c->is_oclgrind) return 0;
    const char *e = getenv("CLNERF_CACHE_DIR"), *x = getenv("XDG_CACHE_HOME"), *h = getenv("HOME");
    if (e) {
        if (!e[0] || !strcmp(e, "0") || !strcmp(e, "off")) return 0;
        snprintf(buf, n, "%s", e);
    } else if (x && x[0]) snprintf(buf, n, "%s/clnerf/kernels", x);
    else if (h && h[0]) snprintf(buf, n, "%s/.cache/clnerf/kernels", h);
    else return 0;
    return 1;
}

static void kb_key(const Clx *c, const char *const *srcs, int nsrc, const char *fullopts, uint64_t key[2]) {
    key[0] = FNV_OFFSET;
    key[1] = 0x6a09e667f3bcc909ull;
    char info[512];
    key_add(key, KB_MAGIC);
    key_add(key, c->platform_name);
    info[0] = 0;
    clGetPlatformInfo(c->platform, CL_PLATFORM_VERSION, sizeof info, info, NULL);
    info[sizeof info - 1] = 0;
    key_add(key, info);
    key_add(key, c->name);
    key_add(key, c->version);
    info[0] = 0;
    clGetDeviceInfo(c->device, CL_DRIVER_VERSION, sizeof info, info, NULL);
    info[sizeof info - 1] = 0;
    key_add(key, info);
    key_add(key, fullopts);
    for (int i = 0; i < nsrc; i++) key_add(key, srcs[i]);
}

/* The program from the cached binary of key, built; NULL when there is none usable
 * (plain stdio, not cn_read_file: a missing file is the usual case, not an error). */
static cl_program kb_load(Clx *c, const char *path, const uint64_t key[2], const char *fullopts) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    KbHead h;
    unsigned char *bin = NULL;
    int ok = fread(&h, sizeof h, 1, f) == 1 && !memcmp(h.magic, KB_MAGIC, sizeof h.magic) && h.key[0] == key[0] &&
             h.key[1] == key[1] && h.len > 0 && h.len < ((uint64_t)1 << 30);
    if (ok) {
        bin = malloc((size_t)h.len);
        ok = bin && fread(bin, 1, (size_t)h.len, f) == h.len && fgetc(f) == EOF &&
             fnv64(FNV_OFFSET, bin, (size_t)h.len) == h.sum;
    }
    fclose(f);
    cl_program p = NULL;
    if (ok) {
        size_t len = (size_t)h.len;
        const unsigned char *b = bin;
        cl_int st = CL_SUCCESS, e;
        p = clCreateProgramWithBinary(c->ctx, 1, &c->device, &len, &b, &st, &e);
        if (e != CL_SUCCESS || st != CL_SUCCESS) p = NULL;
        else if (clBuildProgram(p, 1, &c->device, fullopts, NULL, NULL) != CL_SUCCESS) {
            clReleaseProgram(p);
            p = NULL;
        }
    }
    free(bin);
    return p;
}

/* Writes p's binary for key (atomically; a failure only means no cache). */
static void kb_store(const char *dir, const char *path, const uint64_t key[2], cl_program p) {
    size_t len = 0;
    if (clGetProgramInfo(p, CL_PROGRAM_BINARY_SIZES, sizeof len, &len, NULL) != CL_SUCCESS || !len) return;
    unsigned char *buf = malloc(sizeof(KbHead) + len), *bin = buf ? buf + sizeof(KbHead) : NULL;
    if (!buf) return;
    if (clGetProgramInfo(p, CL_PROGRAM_BINARIES, sizeof bin, &bin, NULL) == CL_SUCCESS) {
        KbHead h;
        memset(&h, 0, sizeof h);
        memcpy(h.magic, KB_MAGIC, sizeof h.magic);
        h.key[0] = key[0]; h.key[1] = key[1];
        h.len = len;
        h.sum = fnv64(FNV_OFFSET, bin, len);
        memcpy(buf, &h, sizeof h);
        int had_err = cn_errmsg()[0] != 0;
        if ((cn_mkdirs(dir) || cn_write_atomic(path, buf, sizeof h + len)) && !had_err) cn_errclear();
    }
    free(buf);
}

cl_program clx_program_try(Clx *c, const char *file, const char *opts) {
    if (!opts) opts = "";
    for (int i = 0; i < c->nprogs; i++)
        if (!strcmp(c->progs[i].file, file) && !strcmp(c->progs[i].opts, opts)) return c->progs[i].prog;
    if (c->nprogs >= (int)(sizeof c->progs / sizeof c->progs[0])) {
        cn_err(CN_ERUNTIME, "too many OpenCL programs");
        return NULL;
    }
    char *own1 = NULL, *own2 = NULL;
    const char *common = clx_source("common.clh", &own1);
    const char *src = common ? clx_source(file, &own2) : NULL;
    if (!common || !src) {
        free(own1); free(own2);
        return NULL;
    }
    char line[512];
    snprintf(line, sizeof line, "\n#line 1 \"%s\"\n", file);
    const char *srcs[3] = {common, line, src};
    char fullopts[1024];
    snprintf(fullopts, sizeof fullopts, "%s %s", clx_default_opts(c), opts);
    char dir[700], path[800];
    uint64_t key[2] = {0, 0};
    int cached = kb_dir(c, dir, sizeof dir);
    if (cached) {
        kb_key(c, srcs, 3, fullopts, key);
        snprintf(path, sizeof path, "%s/%016llx%016llx.bin", dir, (unsigned long long)key[0],
                 (unsigned long long)key[1]);
    }
    cl_int e = CL_SUCCESS;
    cl_program p = cached ? kb_load(c, path, key, fullopts) : NULL;
    int from_bin = p != NULL;
    if (p) c->kb_hits++;
    else {
        p = clCreateProgramWithSource(c->ctx, 3, srcs, NULL, &e);
        if (e != CL_SUCCESS) {
            free(own1); free(own2);
            cn_err(CN_ERUNTIME, "clCreateProgramWithSource(%s) failed: %s", file, clx_errname(e));
            return NULL;
        }
        e = clBuildProgram(p, 1, &c->device, fullopts, NULL, NULL);
    }
    free(own1); free(own2);
    if (e == CL_SUCCESS && clx_fault("build")) e = CL_BUILD_PROGRAM_FAILURE;
    if (e != CL_SUCCESS) {
        size_t n = 0;
        clGetProgramBuildInfo(p, c->device, CL_PROGRAM_BUILD_LOG, 0, NULL, &n);
        char *log = cn_malloc(n + 1);
        log[0] = 0;
        clGetProgramBuildInfo(p, c->device, CL_PROGRAM_BUILD_LOG, n, log, NULL);
        log[n] = 0;
        const char *kdir = getenv("CLNERF_KERNEL_DIR");
        char where[600] = " (the device's compiler rejected it: check it with 'clnerf devices --build' or choose another --device)";
        if (kdir && kdir[0])
            snprintf(where, sizeof where, " (read from CLNERF_KERNEL_DIR=%s: fix that file or unset CLNERF_KERNEL_DIR to use the built-in kernels)", kdir);
        cn_err(CN_ERUNTIME, "building kernel file kernels/%s for '%s' failed: %s%s (options: %s)\n--- build log ---\n%s\n--- end of build log ---",
               file, c->name, clx_errname(e), where, fullopts, log);
        free(log);
        clReleaseProgram(p);
        return NULL;
    }
    if (cached && !from_bin) {
        kb_store(dir, path, key, p);
        c->kb_stores++;
    }
    ClxProg *cp = &c->progs[c->nprogs++];
    snprintf(cp->file, sizeof cp->file, "%s", file);
    snprintf(cp->opts, sizeof cp->opts, "%s", opts);
    cp->prog = p;
    return p;
}

cl_program clx_program(Clx *c, const char *file, const char *opts) {
    cl_program p = clx_program_try(c, file, opts);
    if (!p) cn_die_last(CN_ERUNTIME);
    return p;
}

cl_kernel clx_kernel(Clx *c, const char *file, const char *name, const char *opts) {
    cl_program p = clx_program(c, file, opts);
    for (int i = 0; i < c->nkerns; i++)
        if (c->kerns[i].prog == p && !strcmp(c->kerns[i].name, name)) return c->kerns[i].k;
    if (c->nkerns >= (int)(sizeof c->kerns / sizeof c->kerns[0])) cn_die(CN_ERUNTIME, "too many OpenCL kernels");
    cl_int e;
    cl_kernel k = clCreateKernel(p, name, &e);
    if (e != CL_SUCCESS) cn_die(CN_ERUNTIME, "kernel '%s' not found in kernels/%s: %s", name, file, clx_errname(e));
    ClxKern *ck = &c->kerns[c->nkerns++];
    memset(ck, 0, sizeof *ck);
    ck->prog = p;
    snprintf(ck->name, sizeof ck->name, "%s", name);
    ck->k = k;
    if (clGetKernelWorkGroupInfo(k, c->device, CL_KERNEL_WORK_GROUP_SIZE, sizeof ck->wg_max, &ck->wg_max, NULL) != CL_SUCCESS)
        ck->wg_max = c->max_wg;
    if (clGetKernelWorkGroupInfo(k, c->device, CL_KERNEL_COMPILE_WORK_GROUP_SIZE, sizeof ck->reqd, ck->reqd, NULL) != CL_SUCCESS)
        memset(ck->reqd, 0, sizeof ck->reqd);
    if (clGetKernelWorkGroupInfo(k, c->device, CL_KERNEL_LOCAL_MEM_SIZE, sizeof ck->lmem, &ck->lmem, NULL) != CL_SUCCESS)
        ck->lmem = 0;
    if (clx_fault("wgsize")) ck->wg_max = 1; /* test hook: the device runs this kernel 1 work-item a group */
    if (ck->lmem > c->local_mem)
        cn_die(CN_ERUNTIME, "kernel %s (kernels/%s) needs %llu bytes of local memory, device '%s' has %llu: choose another --device",
               name, file, (unsigned long long)ck->lmem, c->name, (unsigned long long)c->local_mem);
    return k;
}

static ClxKern *kern_info(Clx *c, cl_kernel k) {
    static _Thread_local int last; /* launches repeat a kernel: look there first */
    if (last < c->nkerns && c->kerns[last].k == k) return &c->kerns[last];
    for (int i = 0; i < c->nkerns; i++)
        if (c->kerns[i].k == k) { last = i; return &c->kerns[i]; }
    return NULL;
}

size_t clx_kernel_wg(Clx *c, cl_kernel k) {
    ClxKern *ck = kern_info(c, k);
    return ck ? ck->wg_max : c->max_wg;
}

/* The launch's local size against what the kernel runs with on this device. */
static void launch_check(Clx *c, cl_kernel k, cl_uint dim, const size_t *local) {
    ClxKern *ck = kern_info(c, k);
    if (!ck) return; /* not made by clx_kernel: the driver checks it */
    size_t total = 1;
    char ls[64];
    int n = 0;
    for (cl_uint i = 0; i < dim; i++) {
        total *= local[i];
        n += snprintf(ls + n, sizeof ls - (size_t)n, "%s%zu", i ? " x " : "", local[i]);
    }
    int reqd = ck->reqd[0] != 0;
    for (cl_uint i = 0; i < 3 && reqd; i++)
        if (ck->reqd[i] != (i < dim ? local[i] : 1))
            cn_die(CN_ERUNTIME, "kernel %s: launched with work-groups of %s, its reqd_work_group_size is %zu x %zu x %zu (a bug in clnerf)",
                   ck->name, ls, ck->reqd[0], ck->reqd[1], ck->reqd[2]);
    if (total > ck->wg_max)
        cn_die(CN_ERUNTIME, "kernel %s: work-groups of %s%s%.0f work-items, device '%s' runs it with at most %zu "
               "(CL_KERNEL_WORK_GROUP_SIZE): choose another --device",
               ck->name, dim > 1 ? ls : "", dim > 1 ? " = " : "", (double)total, c->name, ck->wg_max);
    for (cl_uint i = 0; i < dim; i++)
        if (local[i] > c->max_items[i] && c->max_items[i])
            cn_die(CN_ERUNTIME, "kernel %s: work-groups of %s, device '%s' allows at most %zu along dimension %u "
                   "(CL_DEVICE_MAX_WORK_ITEM_SIZES): choose another --device",
                   ck->name, ls, c->name, c->max_items[i], i);
}

// ----------------------------------------------------------------------------
// buffers and launches

cl_mem clx_alloc(Clx *c, size_t bytes) {
    if (bytes == 0) bytes = 4;
    if (bytes > c->max_alloc)
        cn_die(CN_ERUNTIME,
               "a buffer of %.1f MiB exceeds the device's largest allocation (%.1f MiB) on '%s': use a smaller "
               "--chunk/--netchunk or N_rand, or another --device",
               bytes / 1048576.0, c->max_alloc / 1048576.0, c->name);
    cl_int e;
    cl_mem m = clCreateBuffer(c->ctx, CL_MEM_READ_WRITE, bytes, NULL, &e);
    if (e == CL_SUCCESS && clx_fault("alloc")) {
        clReleaseMemObject(m);
        e = CL_MEM_OBJECT_ALLOCATION_FAILURE;
    }
    CL_CHECK_ERR(e, "clCreateBuffer");
    c->bytes_alloc += bytes;
    return m;
}

cl_mem clx_alloc_copy(Clx *c, const void *host, size_t bytes) {
    cl_mem m = clx_alloc(c, bytes);
    if (bytes) clx_write(c, m, host, bytes);
    return m;
}

void clx_free(Clx *c, cl_mem m) {
    if (!m) return;
    size_t sz = 0;
    clGetMemObjectInfo(m, CL_MEM_SIZE, sizeof sz, &sz, NULL);
    c->bytes_alloc -= sz < c->bytes_alloc ? sz : c->bytes_alloc;
    if (c->is_oclgrind) {
        /* Oclgrind 21.10 reuses the id of a released buffer while kernels still hold
         * it as an argument and then reports false uninitialised reads: release late. */
        if (c->ndeferred == c->capdeferred) {
            c->capdeferred = c->capdeferred ? 2 * c->capdeferred : 64;
            c->deferred = cn_realloc(c->deferred, (size_t)c->capdeferred * sizeof *c->deferred);
        }
        c->deferred[c->ndeferred++] = m;
        return;
    }
    clReleaseMemObject(m);
}

void clx_write_at(Clx *c, cl_mem m, size_t off, const void *host, size_t bytes) {
    if (bytes) CL_CHECK(clEnqueueWriteBuffer(c->q, m, CL_TRUE, off, bytes, host, 0, NULL, NULL));
}
void clx_write(Clx *c, cl_mem m, const void *host, size_t bytes) { clx_write_at(c, m, 0, host, bytes); }
void clx_read_at(Clx *c, cl_mem m, size_t off, void *host, size_t bytes) {
    if (bytes) CL_CHECK(clEnqueueReadBuffer(c->q, m, CL_TRUE, off, bytes, host, 0, NULL, NULL));
}
void clx_read(Clx *c, cl_mem m, void *host, size_t bytes) { clx_read_at(c, m, 0, host, bytes); }

void clx_fill0(Clx *c, cl_mem m, size_t bytes) {
    if (!bytes) return;
    if (c->is_oclgrind) {
        /* Oclgrind 21.10 leaves clEnqueueFillBuffer's bytes marked uninitialised in its
         * shadow memory (false reports on the first read): write zeros from the host. */
        void *z = cn_calloc(1, bytes);
        clx_write(c, m, z, bytes);
        free(z);
        return;
    }
    cl_uint zero = 0;
    if (bytes % 4 == 0) {
        CL_CHECK(clEnqueueFillBuffer(c->q, m, &zero, 4, 0, bytes, 0, NULL, NULL));
    } else {
        unsigned char z = 0;
        CL_CHECK(clEnqueueFillBuffer(c->q, m, &z, 1, 0, bytes, 0, NULL, NULL));
    }
}

void clx_copy(Clx *c, cl_mem dst, cl_mem src, size_t bytes) {
    if (bytes) CL_CHECK(clEnqueueCopyBuffer(c->q, src, dst, 0, 0, bytes, 0, NULL, NULL));
}

void clx_copy_region(Clx *c, cl_mem dst, size_t dst_off, cl_mem src, size_t src_off, size_t bytes) {
    if (bytes) CL_CHECK(clEnqueueCopyBuffer(c->q, src, dst, src_off, dst_off, bytes, 0, NULL, NULL));
}

// CLNERF_PROFILE=1: wait for every launch and print the time per kernel at exit
// (a development aid: it serialises the queue, so totals exceed the real step time).
#define PROF_MAX 128
static struct { char name[64]; double s; long n; } g_prof[PROF_MAX];
static int g_nprof = -1;

static void prof_print(void) {
    double tot = 0;
    for (int i = 0; i < g_nprof; i++) tot += g_prof[i].s;
    fprintf(stderr, "kernel profile (CLNERF_PROFILE): %.3f s in all\n", tot);
    for (int i = 0; i < g_nprof; i++)
        fprintf(stderr, "  %-32s %8ld launches %9.3f s %5.1f%%\n", g_prof[i].name, g_prof[i].n, g_prof[i].s,
                100.0 * g_prof[i].s / (tot > 0 ? tot : 1));
}

static void prof_add(cl_kernel k, double s) {
    char name[64] = "?";
    clGetKernelInfo(k, CL_KERNEL_FUNCTION_NAME, sizeof name, name, NULL);
    int i;
    for (i = 0; i < g_nprof; i++) if (!strcmp(g_prof[i].name, name)) break;
    if (i == g_nprof) {
        if (g_nprof == PROF_MAX) return;
        snprintf(g_prof[g_nprof++].name, 64, "%s", name);
    }
    g_prof[i].s += s;
    g_prof[i].n++;
}

void clx_run(Clx *c, cl_kernel k, cl_uint dim, const size_t *global, const size_t *local) {
    if (g_nprof < 0) {
        const char *e = getenv("CLNERF_PROFILE");
        g_nprof = (e && e[0] == '1') ? 0 : -2;
        if (g_nprof == 0) atexit(prof_print);
    }
    double t0 = 0;
    if (g_nprof >= 0) { clFinish(c->q); t0 = cn_now(); }
    size_t g[3];
    for (cl_uint i = 0; i < dim; i++) {
        g[i] = global[i];
        if (local && local[i]) g[i] = (g[i] + local[i] - 1) / local[i] * local[i];
        if (g[i] == 0) return;
    }
    if (local) launch_check(c, k, dim, local);
    if (clx_fault("launch")) clx_fail(CL_OUT_OF_RESOURCES, "clEnqueueNDRangeKernel", __FILE__, __LINE__);
    if (clx_fault("device")) clx_fail(CL_DEVICE_NOT_AVAILABLE, "clEnqueueNDRangeKernel", __FILE__, __LINE__);
    CL_CHECK(clEnqueueNDRangeKernel(c->q, k, dim, NULL, g, local, 0, NULL, NULL));
    if (g_nprof >= 0) { clFinish(c->q); prof_add(k, cn_now() - t0); }
}

void clx_run1(Clx *c, cl_kernel k, size_t n, size_t local) {
    size_t l = local;
    clx_run(c, k, 1, &n, local ? &l : NULL);
}

void clx_finish(Clx *c) { CL_CHECK(clFinish(c->q)); }
