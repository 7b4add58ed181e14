/* info.c - `clnerf info`. */
#include <string.h>

#include "../util/util.h"
#include "cmd.h"

void help_info(FILE *f) { fprintf(f, "usage: clnerf info ...\n(not built yet in this version)\n"); }

int cmd_info(int argc, char **argv) {
    for (int i = 0; i < argc; i++)
        if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) { help_info(stdout); return 0; }
    cn_err(CN_ERUNTIME, "'clnerf info' is not built yet in this version");
    cn_report();
    return CN_ERUNTIME;
}
