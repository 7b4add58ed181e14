/* checkpoint.h - the run directory's checkpoint: model tensors and Adam state in
 * safetensors files, and checkpoint.json pointing to them.
 *
 *   RUN/config.txt                          effective config (key = value, opt_print)
 *   RUN/weights_<step>.safetensors          model tensors, names chosen by the model code
 *   RUN/optimizer_<step>.safetensors        "<name>.exp_avg", "<name>.exp_avg_sq" (Adam m, v)
 *   RUN/checkpoint.json                     step, model, seed, RNG, time, loss, config, and
 *                                           each file's name, byte size and FNV-1a 64 checksum
 *
 * Saving is crash-safe: the new safetensors files are written under step-stamped
 * names (tmp + fsync + rename), then checkpoint.json is atomically replaced to point
 * to them, then older files are deleted (the previous checkpoint's are kept). A crash
 * at any moment leaves checkpoint.json naming a complete, checksummed set. */
#ifndef CLNERF_CHECKPOINT_H
#define CLNERF_CHECKPOINT_H

#include <stdint.h>

#include "config.h"
#include "safetensors.h"

#define CKPT_JSON "checkpoint.json"
#define CKPT_CONFIG "config.txt"

typedef struct CkptState {
    long step;          /* gradient steps completed */
    char model[32];     /* "nerf", "ngp" */
    uint32_t seed;
    uint64_t rng[4];    /* the trainer's RNG state words, saved and restored as is */
    double seconds;     /* training time so far, over every resumed run */
    double loss, psnr;  /* the last step's values (NaN: unknown, stored as null) */
    long rays;          /* the next step's rays when they adapt (target_sample_batch_size); 0: N_rand */
} CkptState;

/* One model tensor. Saving reads data (and exp_avg/exp_avg_sq when non-NULL);
 * loading checks the stored shape against `shape` and fills the same buffers. */
typedef struct CkptTensor {
    const char *name;
    int ndim;
    int64_t shape[ST_MAXDIM];
    float *data;        /* numel floats */
    float *exp_avg;     /* Adam first moment, numel floats, or NULL */
    float *exp_avg_sq;  /* Adam second moment, numel floats, or NULL */
} CkptTensor;

/* Saves a checkpoint of n tensors into dir (created if needed). The optimizer file
 * is written when the tensors carry exp_avg/exp_avg_sq (all or none). cfg may be
 * NULL; otherwise RUN/config.txt is (re)written and checkpoint.json holds the config
 * as an object. Returns 0, CN_EINPUT (bad tensors) or CN_ERUNTIME (I/O). */
int ckpt_save(const char *dir, const CkptState *s, const NerfConfig *cfg, const CkptTensor *t, int n);
/* Loads the checkpoint that checkpoint.json names: checks each file's size and
 * checksum, that the tensor names and shapes are exactly the expected ones (an
 * error names the tensor and both shapes), and fills the buffers and *s. Adam state
 * is loaded only for tensors whose exp_avg is non-NULL (when any is, all must be).
 * Returns 0 or CN_EINPUT with a one-line error naming the file.
 * Readers take no lock (src/train/runlock.h): when the run trains meanwhile and the files
 * read from checkpoint.json are gone or replaced by the time they are opened (the
 * training saved twice since and deleted them), it reads the new checkpoint.json and
 * tries again (3 tries). */
int ckpt_load(const char *dir, CkptState *s, const CkptTensor *t, int n);
/* Tests only: called by ckpt_load after each read of checkpoint.json, before the files it
 * names are opened (NULL: nothing). */
extern void (*ckpt_load_between)(const char *dir);
/* 1 when dir holds a checkpoint.json. */
int ckpt_exists(const char *dir);
/* Writes RUN/config.txt (the effective config as key = value) atomically. */
int ckpt_write_config(const char *dir, const NerfConfig *cfg);
/* Reads RUN/config.txt over the defaults (for render/eval and resuming); every key
 * then counts as given (NerfConfig.given), so no per-model default replaces one. */
int ckpt_read_config(const char *dir, NerfConfig *cfg);
/* FNV-1a 64 of a byte range (the checksum recorded for each file). */
uint64_t ckpt_fnv1a64(const void *data, size_t n);

#endif
