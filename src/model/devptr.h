/* devptr.h - a device pointer: a buffer plus an offset in floats, so that one
 * parameter buffer per network holds every weight (and its gradient and Adam
 * moments in the same layout) without OpenCL sub-buffer alignment rules. */
#ifndef CLNERF_DEVPTR_H
#define CLNERF_DEVPTR_H

#include "../cl/clx.h"

typedef struct DevPtr {
    cl_mem buf;       /* NULL: absent */
    cl_uint off;      /* offset in floats */
} DevPtr;

static inline DevPtr dp(cl_mem b, size_t off) { DevPtr p = {b, (cl_uint)off}; return p; }
static inline DevPtr dp_null(void) { DevPtr p = {NULL, 0}; return p; }

#endif
