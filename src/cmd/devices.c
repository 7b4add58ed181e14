/* devices.c - `clnerf devices`: list platforms and devices; --build compiles every
 * kernel file on the chosen device (and prints the build log of any that fail). */
#include <stdlib.h>
#include <string.h>

#include "../cl/clx.h"
#include "../cli/opt.h"
#include "../util/util.h"
#include "cmd.h"

typedef struct {
    char device[OPT_STRLEN];
    int build, kernels;
} DevOpts;

static const OptDef dev_opts[] = {
    OPT_S(DevOpts, device, "device", "auto", "device for --build: auto, cpu, gpu, accelerator, P:D, N, or part of a platform's name (Intel, PoCL) or a device's"),
    OPT_B(DevOpts, build, "build", "false", "build every kernel file on the device and report"),
    OPT_B(DevOpts, kernels, "kernels", "false", "with --build: each kernel's largest work-group on the device "
          "(CL_KERNEL_WORK_GROUP_SIZE), its reqd_work_group_size, local and private memory"),
    OPT_END,
};

static DevOpts g_o;
static unsigned char g_given[OPT_MAXROWS]; /* which options were given (opt_was_set) */
static const OptGroup groups[] = {{"options", dev_opts, &g_o, g_given}};

void help_devices(FILE *f) {
    opt_help(f, "usage: clnerf devices [--build [--kernels]] [--device SPEC]\n"
                "Lists every OpenCL platform and device: index P:D, name, type, compute units, global memory,\n"
                "OpenCL C version. The default device is the first GPU, else the CPU.",
             groups, 1);
}

/* One line a kernel of p: what a launch may use on this device and what it holds. */
static void print_kernels(Clx *c, cl_program p) {
    cl_uint n = 0;
    if (clCreateKernelsInProgram(p, 0, NULL, &n) != CL_SUCCESS || n == 0) return;
    cl_kernel *ks = cn_calloc(n, sizeof *ks);
    if (clCreateKernelsInProgram(p, n, ks, NULL) == CL_SUCCESS) {
        for (cl_uint i = 0; i < n; i++) {
            char name[128] = "?";
            size_t wg = 0, reqd[3] = {0, 0, 0};
            cl_ulong lmem = 0, pmem = 0;
            clGetKernelInfo(ks[i], CL_KERNEL_FUNCTION_NAME, sizeof name, name, NULL);
            clGetKernelWorkGroupInfo(ks[i], c->device, CL_KERNEL_WORK_GROUP_SIZE, sizeof wg, &wg, NULL);
            clGetKernelWorkGroupInfo(ks[i], c->device, CL_KERNEL_COMPILE_WORK_GROUP_SIZE, sizeof reqd, reqd, NULL);
            clGetKernelWorkGroupInfo(ks[i], c->device, CL_KERNEL_LOCAL_MEM_SIZE, sizeof lmem, &lmem, NULL);
            clGetKernelWorkGroupInfo(ks[i], c->device, CL_KERNEL_PRIVATE_MEM_SIZE, sizeof pmem, &pmem, NULL);
            char rq[64] = "none";
            if (reqd[0]) snprintf(rq, sizeof rq, "%zu x %zu x %zu", reqd[0], reqd[1], reqd[2]);
            printf("  %-24s work-group <= %5zu, reqd %-12s local %6llu B, private %6llu B\n", name, wg, rq,
                   (unsigned long long)lmem, (unsigned long long)pmem);
            clReleaseKernel(ks[i]);
        }
    }
    free(ks);
}

int cmd_devices(int argc, char **argv) {
    opt_defaults(groups, 1);
    CMD_PARSE(groups, 1, argc, argv, help_devices);
    int rc = clx_list(stdout);
    if (rc) { cn_report(); return rc; }
    Clx c;
    if ((rc = clx_open(&c, g_o.device)) != 0) { cn_report(); return rc; }
    printf("default choice for --device %s: %d:%d %s\n", g_o.device, c.pidx, c.didx, c.name);
    if (g_o.build) {
        const char *const *names = clx_source_names();
        int nbad = 0;
        for (int i = 0; names[i]; i++) {
            size_t n = strlen(names[i]);
            if (n < 3 || strcmp(names[i] + n - 3, ".cl")) continue;
            double t0 = cn_now();
            cl_program p = clx_program_try(&c, names[i], "");
            if (!p) { cn_report(); nbad++; continue; }
            printf("built kernels/%s in %.2f s\n", names[i], cn_now() - t0);
            if (g_o.kernels) print_kernels(&c, p);
        }
        clx_close(&c);
        if (nbad) return CN_ERUNTIME;
        return 0;
    }
    clx_close(&c);
    return 0;
}
