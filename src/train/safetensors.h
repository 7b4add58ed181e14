/* safetensors.h - reading and writing the safetensors format
 * (https://github.com/huggingface/safetensors): an 8-byte little-endian header
 * length N, a JSON header of N bytes (padded with spaces to a multiple of 8)
 *   {"__metadata__": {"k": "v"}, "name": {"dtype": "F32", "shape": [2, 3], "data_offsets": [a, b]}, ...}
 * then the tensor bytes, contiguous and in offset order. The writer produces the
 * same bytes as Python's safetensors.numpy.save_file (F32; tensors sorted by name;
 * metadata in insertion order, byte-exact with one metadata key). The reader checks
 * everything (sizes, offsets, shapes, JSON) and converts F32/F16/BF16/F64 to float. */
#ifndef CLNERF_SAFETENSORS_H
#define CLNERF_SAFETENSORS_H

#include <stddef.h>
#include <stdint.h>

#define ST_MAXDIM 8
#define ST_MAX_HEADER (100u << 20) /* as the reference implementation */

// ---------------------------------------------------------------------------
// reading

typedef struct St St;

/* Opens and fully validates a file; every tensor is converted to float in memory.
 * Returns NULL with a recorded CN_EINPUT error naming the file (and tensor). */
St *st_open(const char *path);
/* The same from bytes in memory; `name` is used in errors. */
St *st_open_mem(const void *buf, size_t len, const char *name);
void st_close(St *st);

/* Number of tensors and the i-th name (in file offset order). */
int st_count(const St *st);
const char *st_name(const St *st, int i);
/* A tensor's float data (NULL when absent; no error recorded), its shape and rank.
 * shape/ndim may be NULL. The pointers live until st_close. */
const float *st_get(const St *st, const char *name, const int64_t **shape, int *ndim);
/* The tensor's dtype as stored ("F32", "F16", "BF16", "F64"), or NULL when absent. */
const char *st_dtype(const St *st, const char *name);
/* A __metadata__ value, or NULL. */
const char *st_meta(const St *st, const char *key);
/* Element count of a shape (1 for a scalar). */
int64_t st_numel(const int64_t *shape, int ndim);

// ---------------------------------------------------------------------------
// writing

typedef struct StWriter StWriter;

StWriter *st_writer_new(void);
void st_writer_free(StWriter *w);
/* Adds an F32 tensor. The name is copied; `data` (numel floats) is NOT: it must stay
 * valid until st_write. Returns 0, or CN_EINPUT on a duplicate name or a bad shape. */
int st_writer_add(StWriter *w, const char *name, int ndim, const int64_t *shape, const float *data);
/* Adds a __metadata__ entry (copied). */
int st_writer_meta(StWriter *w, const char *key, const char *value);
/* Writes the file atomically (tmp file, fsync, rename). 0 or CN_ERUNTIME. */
int st_write(const char *path, const StWriter *w);
/* The file's bytes in memory (malloc'd, *len set); NULL only on a bad writer. */
unsigned char *st_serialize(const StWriter *w, size_t *len);

#endif
