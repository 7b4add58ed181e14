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
    int build;
} DevOpts;

static const OptDef dev_opts[] = {
    OPT_S(DevOpts, device, "device", "auto", "device for --build: auto, cpu, gpu, accelerator, P:D, N or part of a name"),
    OPT_B(DevOpts, build, "build", "false", "build every kernel file on the device and report"),
    OPT_END,
};

static DevOpts g_o;
static unsigned char g_given[OPT_MAXROWS]; /* which options were given (opt_was_set) */
static const OptGroup groups[] = {{"options", dev_opts, &g_o, g_given}};

void help_devices(FILE *f) {
    opt_help(f, "usage: clnerf devices [--build] [--device SPEC]\n"
                "Lists every OpenCL platform and device: index P:D, name, type, compute units, global memory,\n"
                "OpenCL C version. The default device is the first GPU, else the CPU.",
             groups, 1);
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
        }
        clx_close(&c);
        if (nbad) return CN_ERUNTIME;
        return 0;
    }
    clx_close(&c);
    return 0;
}
