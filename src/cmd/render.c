/* render.c - `clnerf render`. */
#include <string.h>

#include "../util/util.h"
#include "cmd.h"

void help_render(FILE *f) { fprintf(f, "usage: clnerf render ...\n(not built yet in this version)\n"); }

int cmd_render(int argc, char **argv) {
    for (int i = 0; i < argc; i++)
        if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) { help_render(stdout); return 0; }
    cn_err(CN_ERUNTIME, "'clnerf render' is not built yet in this version");
    cn_report();
    return CN_ERUNTIME;
}
