/* synth.c - `clnerf synth`. */
#include <string.h>

#include "../util/util.h"
#include "cmd.h"

void help_synth(FILE *f) { fprintf(f, "usage: clnerf synth ...\n(not built yet in this version)\n"); }

int cmd_synth(int argc, char **argv) {
    for (int i = 0; i < argc; i++)
        if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) { help_synth(stdout); return 0; }
    cn_err(CN_ERUNTIME, "'clnerf synth' is not built yet in this version");
    cn_report();
    return CN_ERUNTIME;
}
