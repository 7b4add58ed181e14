/* main.c - clnerf: a NeRF trainer, renderer and evaluator on OpenCL. Subcommand dispatch. */
#include <stdio.h>
#include <string.h>

#include "cmd/cmd.h"
#include "mpi/par.h"

static const Command commands[] = {
    {"train", "train a NeRF (vanilla or --model ngp) on a scene", cmd_train, help_train},
    {"render", "render novel views, depth and opacity of a trained run", cmd_render, help_render},
    {"eval", "PSNR, SSIM and LPIPS against ground truth, per image and mean", cmd_eval, help_eval},
    {"bench", "kernel and end-to-end throughput against this machine's limits", cmd_bench, help_bench},
    {"info", "describe a scene directory (format, splits, cameras)", cmd_info, help_info},
    {"synth", "write the built-in procedural scene with exact depth", cmd_synth, help_synth},
    {"prepare", "photos or a video to a scene: cameras by COLMAP, frames by ffmpeg", cmd_prepare, help_prepare},
    {"view", "the live viewer in the browser: orbit a trained run, its cameras, depth", cmd_view, help_view},
    {"devices", "list the OpenCL platforms and devices", cmd_devices, help_devices},
};
#define NCMD (int)(sizeof commands / sizeof commands[0])

static void usage(FILE *f, int full) {
    fprintf(f, "clnerf %s - neural radiance fields on OpenCL (CPU through PoCL, or any GPU)\n\n", CLNERF_VERSION);
    fprintf(f, "usage: clnerf COMMAND [--option value ...]\n\ncommands:\n");
    for (int i = 0; i < NCMD; i++) fprintf(f, "  %-8s %s\n", commands[i].name, commands[i].summary);
    fprintf(f, "\nexit codes: 0 success, 1 runtime failure, 2 bad usage or bad input\n");
    if (!full) {
        fprintf(f, "'clnerf --help' lists every option of every command; 'clnerf COMMAND --help' one command's.\n");
        return;
    }
    for (int i = 0; i < NCMD; i++) {
        fprintf(f, "\n==== clnerf %s ====\n", commands[i].name);
        commands[i].help(f);
    }
}

int main(int argc, char **argv) {
    if (argc < 2) {
        usage(stderr, 0);
        return 2;
    }
    if (!strcmp(argv[1], "--help") || !strcmp(argv[1], "-h") || !strcmp(argv[1], "help")) {
        usage(stdout, 1);
        return 0;
    }
    if (!strcmp(argv[1], "--version")) {
        printf("clnerf %s\n", CLNERF_VERSION);
        return 0;
    }
    for (int i = 0; i < NCMD; i++)
        if (!strcmp(argv[1], commands[i].name)) {
            /* under mpirun: MPI for train, render and eval (src/mpi/par.h) */
            if (par_init(&argc, &argv) != 0) return 1;
            int rc = commands[i].run(argc - 2, argv + 2);
            /* a rank that fails alone would leave the others waiting: end the job */
            if (rc != 0 && par_size() > 1) par_abort(rc);
            par_finalize();
            return rc;
        }
    fprintf(stderr, "clnerf: error: unknown command '%s'\n", argv[1]);
    usage(stderr, 0);
    return 2;
}
