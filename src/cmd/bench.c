/* bench.c - `clnerf bench`. */
#include <string.h>

#include "../util/util.h"
#include "cmd.h"

void help_bench(FILE *f) { fprintf(f, "usage: clnerf bench ...\n(not built yet in this version)\n"); }

int cmd_bench(int argc, char **argv) {
    for (int i = 0; i < argc; i++)
        if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) { help_bench(stdout); return 0; }
    cn_err(CN_ERUNTIME, "'clnerf bench' is not built yet in this version");
    cn_report();
    return CN_ERUNTIME;
}
