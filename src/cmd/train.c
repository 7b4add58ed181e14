/* train.c - `clnerf train`. */
#include <string.h>

#include "../util/util.h"
#include "cmd.h"

void help_train(FILE *f) { fprintf(f, "usage: clnerf train ...\n(not built yet in this version)\n"); }

int cmd_train(int argc, char **argv) {
    for (int i = 0; i < argc; i++)
        if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) { help_train(stdout); return 0; }
    cn_err(CN_ERUNTIME, "'clnerf train' is not built yet in this version");
    cn_report();
    return CN_ERUNTIME;
}
