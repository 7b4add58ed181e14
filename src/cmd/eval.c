/* eval.c - `clnerf eval`. */
#include <string.h>

#include "../util/util.h"
#include "cmd.h"

void help_eval(FILE *f) { fprintf(f, "usage: clnerf eval ...\n(not built yet in this version)\n"); }

int cmd_eval(int argc, char **argv) {
    for (int i = 0; i < argc; i++)
        if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) { help_eval(stdout); return 0; }
    cn_err(CN_ERUNTIME, "'clnerf eval' is not built yet in this version");
    cn_report();
    return CN_ERUNTIME;
}
