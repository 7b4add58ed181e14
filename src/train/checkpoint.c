/* checkpoint.c - see checkpoint.h: saving in a crash-safe order, loading with every
 * check (sizes, checksums, tensor names and shapes). */
#define _POSIX_C_SOURCE 200809L
#include "checkpoint.h"

#include <dirent.h>
#include <errno.h>
#include <inttypes.h>
#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "../util/util.h"

#define CKPT_FORMAT "clnerf-checkpoint"
#define CKPT_VERSION 1
#define PATHN 4096

/* One file named by checkpoint.json. */
typedef struct CkptFile {
    char name[256];
    long long bytes;
    uint64_t fnv;
} CkptFile;

uint64_t ckpt_fnv1a64(const void *data, size_t n) {
    const unsigned char *p = data;
    uint64_t h = 0xcbf29ce484222325ull;
    for (size_t i = 0; i < n; i++) h = (h ^ p[i]) * 0x100000001b3ull;
    return h;
}

int ckpt_exists(const char *dir) {
    char p[PATHN];
    return cn_file_exists(cn_path_join(p, sizeof p, dir, CKPT_JSON));
}

// ---------------------------------------------------------------------------
// config

static int print_config(FILE *f, void *arg) {
    OptGroup g;
    nerf_config_group((NerfConfig *)arg, &g);
    fprintf(f, "# effective configuration (clnerf); read back with --config\n");
    opt_print(f, &g, 1);
    return ferror(f) ? cn_err(CN_ERUNTIME, "write error") : 0;
}

int ckpt_write_config(const char *dir, const NerfConfig *cfg) {
    char p[PATHN];
    int rc = cn_mkdirs(dir);
    if (rc) return rc;
    return cn_write_atomic_fn(cn_path_join(p, sizeof p, dir, CKPT_CONFIG), print_config, (void *)cfg);
}

int ckpt_read_config(const char *dir, NerfConfig *cfg) {
    char p[PATHN];
    OptGroup g;
    nerf_config_defaults(cfg);
    /* runs from before the key trained bounded; newer ones hold the resolved value */
    snprintf(cfg->unbounded, sizeof cfg->unbounded, "False");
    /* runs from before n_levels / n_features_per_level had 16 levels x 2 features,
     * whatever the defaults become (newer config.txt files hold both keys) */
    cfg->n_levels = 16;
    cfg->n_features_per_level = 2;
    /* and trained without random backgrounds (random_bkgd's default was False); their
     * rays followed the dataset's pixel convention (-2: the format's, never auto's
     * resolution; their scene.json says which) */
    cfg->random_bkgd = 0;
    cfg->pixel_offset = -2;
    nerf_config_group(cfg, &g);
    int rc = opt_parse_file(&g, 1, cn_path_join(p, sizeof p, dir, CKPT_CONFIG));
    /* every key is the run's: a key its config.txt lacks stands for the value runs had
     * before the key existed (set above, or the table's default), never a per-model
     * default (a resumed run trains on as it trained: nerf_config_model_defaults leaves
     * given keys alone) */
    if (rc == 0) opt_mark_all_given(&g, 1);
    return rc;
}

static json_t *config_json(const NerfConfig *cfg) {
    json_t *o = json_object();
    for (const OptDef *d = nerf_config_defs; d->name; d++) {
        const char *field = (const char *)cfg + d->off;
        json_t *v = NULL;
        switch (d->type) {
        case OPT_STR: v = json_string(field); break;
        case OPT_INT: v = json_integer(*(const int *)field); break;
        case OPT_FLOAT: v = json_real(*(const double *)field); break;
        case OPT_BOOL: v = json_boolean(*(const int *)field); break;
        case OPT_AUTO: v = *(const int *)field < 0 ? json_string("auto") : json_boolean(*(const int *)field); break;
        case OPT_INTLIST: {
            const IntList *l = (const IntList *)field;
            v = json_array();
            for (int i = 0; i < l->n; i++) json_array_append_new(v, json_integer(l->v[i]));
            break;
        }
        }
        json_object_set_new(o, d->name, v ? v : json_null());
    }
    return o;
}

// ---------------------------------------------------------------------------
// checkpoint.json

static json_t *file_json(const CkptFile *f) {
    char hex[32];
    snprintf(hex, sizeof hex, "%016" PRIx64, f->fnv);
    return json_pack("{s:s, s:I, s:s}", "name", f->name, "bytes", (json_int_t)f->bytes, "fnv1a64", hex);
}

static json_t *real_or_null(double x) { return isfinite(x) ? json_real(x) : json_null(); }

static json_t *state_json(const CkptState *s, const NerfConfig *cfg, const CkptFile *w, const CkptFile *o, int n) {
    json_t *rng = json_array();
    for (int i = 0; i < 4; i++) {
        char hex[32];
        snprintf(hex, sizeof hex, "%016" PRIx64, s->rng[i]);
        json_array_append_new(rng, json_string(hex));
    }
    json_t *files = json_object();
    json_object_set_new(files, "weights", file_json(w));
    if (o) json_object_set_new(files, "optimizer", file_json(o));
    json_t *j = json_object();
    json_object_set_new(j, "format", json_string(CKPT_FORMAT));
    json_object_set_new(j, "version", json_integer(CKPT_VERSION));
    json_object_set_new(j, "step", json_integer(s->step));
    json_object_set_new(j, "model", json_string(s->model));
    json_object_set_new(j, "seed", json_integer(s->seed));
    json_object_set_new(j, "rng", rng);
    json_object_set_new(j, "seconds", json_real(isfinite(s->seconds) ? s->seconds : 0));
    json_object_set_new(j, "loss", real_or_null(s->loss));
    json_object_set_new(j, "psnr", real_or_null(s->psnr));
    if (s->rays > 0) json_object_set_new(j, "rays_per_step", json_integer(s->rays));
    json_object_set_new(j, "tensors", json_integer(n));
    json_object_set_new(j, "files", files);
    if (cfg) json_object_set_new(j, "config", config_json(cfg));
    return j;
}

static int parse_file(const char *where, json_t *files, const char *key, CkptFile *f) {
    json_t *o = json_object_get(files, key);
    const char *name = NULL, *hex = NULL;
    json_int_t bytes = -1;
    if (!o || json_unpack(o, "{s:s, s:I, s:s}", "name", &name, "bytes", &bytes, "fnv1a64", &hex) != 0 || bytes < 0)
        return cn_err(CN_EINPUT, "%s: files.%s: expected {name, bytes, fnv1a64}", where, key);
    if (strchr(name, '/') || strlen(name) >= sizeof f->name)
        return cn_err(CN_EINPUT, "%s: files.%s: bad file name '%s'", where, key, name);
    char *end;
    errno = 0;
    f->fnv = strtoull(hex, &end, 16);
    if (errno || *end || strlen(hex) != 16) return cn_err(CN_EINPUT, "%s: files.%s: bad fnv1a64 '%s'", where, key, hex);
    snprintf(f->name, sizeof f->name, "%s", name);
    f->bytes = bytes;
    return 0;
}

static double real_or_nan(json_t *v) { return json_is_number(v) ? json_number_value(v) : NAN; }

/* Reads checkpoint.json into the state and the file entries (o->name[0] == 0 when
 * there is no optimizer file). */
static int read_json(const char *dir, CkptState *s, CkptFile *w, CkptFile *o, int *ntensors) {
    char path[PATHN];
    cn_path_join(path, sizeof path, dir, CKPT_JSON);
    if (!cn_file_exists(path)) return cn_err(CN_EINPUT, "%s: no checkpoint in this directory (%s is missing)", dir, CKPT_JSON);
    json_error_t jerr;
    json_t *j = json_load_file(path, JSON_REJECT_DUPLICATES, &jerr);
    if (!j) return cn_err(CN_EINPUT, "%s: not valid JSON: %s (line %d)", path, jerr.text, jerr.line);
    int rc = 0;
    const char *fmt = NULL, *model = NULL;
    json_int_t version = 0, step = -1, seed = 0, nt = -1;
    json_t *rng = NULL, *files = NULL;
    memset(s, 0, sizeof *s);
    if (json_unpack(j, "{s:s, s:I, s:I, s:s, s:I, s:o, s:I, s:o}", "format", &fmt, "version", &version, "step", &step, "model", &model,
                    "seed", &seed, "rng", &rng, "tensors", &nt, "files", &files) != 0 ||
        strcmp(fmt, CKPT_FORMAT) != 0) {
        rc = cn_err(CN_EINPUT, "%s: not a clnerf checkpoint (needs format, version, step, model, seed, rng, tensors, files)", path);
        goto done;
    }
    if (version != CKPT_VERSION) {
        rc = cn_err(CN_EINPUT, "%s: version %lld, this clnerf reads version %d", path, (long long)version, CKPT_VERSION);
        goto done;
    }
    if (step < 0 || seed < 0 || seed > 0xffffffffll || nt < 0 || nt > 0x7fffffff || !json_is_array(rng) || json_array_size(rng) != 4 || !json_is_object(files)) {
        rc = cn_err(CN_EINPUT, "%s: bad step, seed, tensors or rng", path);
        goto done;
    }
    for (int i = 0; i < 4; i++) {
        const char *hex = json_string_value(json_array_get(rng, (size_t)i));
        char *end;
        if (!hex || strlen(hex) != 16 || (s->rng[i] = strtoull(hex, &end, 16), *end)) {
            rc = cn_err(CN_EINPUT, "%s: rng[%d] is not a 16-digit hex string", path, i);
            goto done;
        }
    }
    s->step = (long)step;
    s->seed = (uint32_t)seed;
    snprintf(s->model, sizeof s->model, "%s", model);
    s->seconds = real_or_nan(json_object_get(j, "seconds"));
    if (!isfinite(s->seconds)) s->seconds = 0;
    s->loss = real_or_nan(json_object_get(j, "loss"));
    s->psnr = real_or_nan(json_object_get(j, "psnr"));
    json_t *rps = json_object_get(j, "rays_per_step");
    s->rays = 0;
    if (rps && (!json_is_integer(rps) || json_integer_value(rps) < 1 || json_integer_value(rps) > (1 << 24))) {
        rc = cn_err(CN_EINPUT, "%s: 'rays_per_step' must be an integer in 1..2^24", path);
        goto done;
    }
    if (rps) s->rays = (long)json_integer_value(rps);
    *ntensors = (int)nt;
    if ((rc = parse_file(path, files, "weights", w)) != 0) goto done;
    o->name[0] = 0;
    if (json_object_get(files, "optimizer") && (rc = parse_file(path, files, "optimizer", o)) != 0) goto done;
done:
    json_decref(j);
    return rc;
}

// ---------------------------------------------------------------------------
// saving

/* Size and checksum of a file as it is on disk. */
static int stat_file(const char *dir, CkptFile *f) {
    char path[PATHN];
    size_t len;
    char *buf = cn_read_file(cn_path_join(path, sizeof path, dir, f->name), &len);
    if (!buf) return CN_ERUNTIME;
    f->bytes = (long long)len;
    f->fnv = ckpt_fnv1a64(buf, len);
    free(buf);
    return 0;
}

/* weights_<step>.safetensors, or weights_<step>b.safetensors when the plain name is
 * the one the current checkpoint.json points to (saving the same step twice must
 * not overwrite the file of the checkpoint that is still current). */
static void stamp_name(char *buf, size_t n, const char *kind, long step, const char *current) {
    snprintf(buf, n, "%s_%08ld.safetensors", kind, step);
    if (!strcmp(buf, current)) snprintf(buf, n, "%s_%08ldb.safetensors", kind, step);
}

static int write_tensors(const char *dir, const char *name, const CkptTensor *t, int n, int adam) {
    char path[PATHN], key[1024];
    StWriter *w = st_writer_new();
    int rc = st_writer_meta(w, "format", "pt");
    for (int i = 0; i < n && !rc; i++) {
        if (!adam) {
            rc = st_writer_add(w, t[i].name, t[i].ndim, t[i].shape, t[i].data);
            continue;
        }
        snprintf(key, sizeof key, "%s.exp_avg", t[i].name);
        rc = st_writer_add(w, key, t[i].ndim, t[i].shape, t[i].exp_avg);
        snprintf(key, sizeof key, "%s.exp_avg_sq", t[i].name);
        if (!rc) rc = st_writer_add(w, key, t[i].ndim, t[i].shape, t[i].exp_avg_sq);
    }
    if (!rc) rc = st_write(cn_path_join(path, sizeof path, dir, name), w);
    st_writer_free(w);
    return rc;
}

static int has_prefix(const char *s, const char *p) { return !strncmp(s, p, strlen(p)); }

/* Deletes weights_ and optimizer_ files (and leftover tmp files) not in keep[]. */
static void delete_stale(const char *dir, const char *const *keep, int nkeep) {
    DIR *d = opendir(dir);
    if (!d) return;
    struct dirent *e;
    while ((e = readdir(d)) != NULL) {
        const char *nm = e->d_name;
        if (!has_prefix(nm, "weights_") && !has_prefix(nm, "optimizer_")) continue;
        if (!strstr(nm, ".safetensors")) continue;
        int kept = 0;
        for (int i = 0; i < nkeep; i++)
            if (keep[i][0] && !strcmp(nm, keep[i])) kept = 1;
        if (kept) continue;
        char path[PATHN];
        unlink(cn_path_join(path, sizeof path, dir, nm));
    }
    closedir(d);
}

static int check_tensors(const CkptTensor *t, int n, int *adam) {
    int nadam = 0;
    for (int i = 0; i < n; i++) {
        if (!t[i].name || !t[i].data) return cn_err(CN_EINPUT, "checkpoint: tensor %d has no name or data", i);
        if (!t[i].exp_avg != !t[i].exp_avg_sq)
            return cn_err(CN_EINPUT, "checkpoint: tensor '%s': exp_avg and exp_avg_sq must both be given or both NULL", t[i].name);
        nadam += t[i].exp_avg != NULL;
    }
    if (nadam && nadam != n) return cn_err(CN_EINPUT, "checkpoint: Adam state given for %d of %d tensors (all or none)", nadam, n);
    *adam = nadam > 0;
    return 0;
}

int ckpt_save(const char *dir, const CkptState *s, const NerfConfig *cfg, const CkptTensor *t, int n) {
    int adam, rc;
    if ((rc = check_tensors(t, n, &adam)) != 0) return rc;
    if ((rc = cn_mkdirs(dir)) != 0) return rc;
    if (cfg && (rc = ckpt_write_config(dir, cfg)) != 0) return rc;
    /* the checkpoint that is current now: its files are kept */
    CkptState old;
    CkptFile ow = {{0}, 0, 0}, oo = {{0}, 0, 0}, w = {{0}, 0, 0}, o = {{0}, 0, 0};
    int ont;
    if (!ckpt_exists(dir) || read_json(dir, &old, &ow, &oo, &ont) != 0) {
        ow.name[0] = oo.name[0] = 0;
        cn_errclear();
    }
    stamp_name(w.name, sizeof w.name, "weights", s->step, ow.name);
    if ((rc = write_tensors(dir, w.name, t, n, 0)) != 0 || (rc = stat_file(dir, &w)) != 0) return rc;
    if (adam) {
        stamp_name(o.name, sizeof o.name, "optimizer", s->step, oo.name);
        if ((rc = write_tensors(dir, o.name, t, n, 1)) != 0 || (rc = stat_file(dir, &o)) != 0) return rc;
    }
    json_t *j = state_json(s, cfg, &w, adam ? &o : NULL, n);
    char *text = json_dumps(j, JSON_INDENT(2) | JSON_REAL_PRECISION(17));
    json_decref(j);
    if (!text) return cn_err(CN_ERUNTIME, "%s: cannot format %s", dir, CKPT_JSON);
    size_t len = strlen(text);
    char path[PATHN], *withnl = cn_malloc(len + 2);
    memcpy(withnl, text, len);
    withnl[len] = '\n';
    free(text);
    rc = cn_write_atomic(cn_path_join(path, sizeof path, dir, CKPT_JSON), withnl, len + 1);
    free(withnl);
    if (rc) return rc;
    const char *keep[4] = {w.name, o.name, ow.name, oo.name};
    delete_stale(dir, keep, 4);
    return 0;
}

// ---------------------------------------------------------------------------
// loading

/* Reads one referenced file and checks its size and checksum. */
static St *open_checked(const char *dir, const CkptFile *f) {
    char path[PATHN];
    cn_path_join(path, sizeof path, dir, f->name);
    size_t len;
    char *buf = cn_read_file(path, &len);
    if (!buf) return NULL;
    St *st = NULL;
    if ((long long)len != f->bytes)
        cn_err(CN_EINPUT, "%s: %zu bytes, %s records %lld (truncated or replaced file)", path, len, CKPT_JSON, f->bytes);
    else if (ckpt_fnv1a64(buf, len) != f->fnv)
        cn_err(CN_EINPUT, "%s: checksum mismatch with %s (corrupted file)", path, CKPT_JSON);
    else st = st_open_mem(buf, len, path);
    free(buf);
    return st;
}

/* Copies tensor `key` (expected shape of t) from st into dst. */
static int take(const St *st, const char *file, const char *key, const CkptTensor *t, float *dst) {
    const int64_t *shape;
    int ndim;
    const float *src = st_get(st, key, &shape, &ndim);
    if (!src) return cn_err(CN_EINPUT, "%s: tensor '%s' is missing (a checkpoint of a different model?)", file, key);
    int same = ndim == t->ndim;
    for (int i = 0; same && i < ndim; i++) same = shape[i] == t->shape[i];
    if (!same) {
        char a[160] = "[", b[160] = "[";
        for (int i = 0; i < ndim; i++) snprintf(a + strlen(a), sizeof a - strlen(a), i ? ", %lld" : "%lld", (long long)shape[i]);
        for (int i = 0; i < t->ndim; i++) snprintf(b + strlen(b), sizeof b - strlen(b), i ? ", %lld" : "%lld", (long long)t->shape[i]);
        return cn_err(CN_EINPUT, "%s: tensor '%s' has shape %s], the model expects %s] (a different architecture?)", file, key, a, b);
    }
    memcpy(dst, src, (size_t)st_numel(shape, ndim) * sizeof(float));
    return 0;
}

/* Every tensor of the file must be expected (same count, all found). */
static int check_count(const St *st, const char *file, int want) {
    if (st_count(st) == want) return 0;
    return cn_err(CN_EINPUT, "%s: %d tensors, the model has %d (a checkpoint of a different model?)", file, st_count(st), want);
}

void (*ckpt_load_between)(const char *dir);

/* Loads the files w and o (as read from checkpoint.json) into the tensors. */
static int load_files(const char *dir, const CkptFile *w, const CkptFile *o, int nt, const CkptTensor *t, int n, int adam) {
    char wpath[PATHN], opath[PATHN];
    cn_path_join(wpath, sizeof wpath, dir, w->name);
    cn_path_join(opath, sizeof opath, dir, o->name);
    if (nt != n) return cn_err(CN_EINPUT, "%s/%s: %d tensors, the model has %d (a checkpoint of a different model?)", dir, CKPT_JSON, nt, n);
    if (adam && !o->name[0]) return cn_err(CN_EINPUT, "%s/%s: the checkpoint has no optimizer state", dir, CKPT_JSON);
    St *ws = open_checked(dir, w), *os = NULL;
    if (!ws) return CN_EINPUT;
    int rc = check_count(ws, wpath, n);
    for (int i = 0; i < n && !rc; i++) rc = take(ws, wpath, t[i].name, &t[i], t[i].data);
    if (!rc && adam) {
        if (!(os = open_checked(dir, o))) rc = CN_EINPUT;
        if (!rc) rc = check_count(os, opath, 2 * n);
        char key[1024];
        for (int i = 0; i < n && !rc; i++) {
            snprintf(key, sizeof key, "%s.exp_avg", t[i].name);
            rc = take(os, opath, key, &t[i], t[i].exp_avg);
            snprintf(key, sizeof key, "%s.exp_avg_sq", t[i].name);
            if (!rc) rc = take(os, opath, key, &t[i], t[i].exp_avg_sq);
        }
    }
    st_close(ws);
    st_close(os);
    return rc;
}

static int same_file(const CkptFile *a, const CkptFile *b) {
    return !strcmp(a->name, b->name) && a->bytes == b->bytes && a->fnv == b->fnv;
}

int ckpt_load(const char *dir, CkptState *s, const CkptTensor *t, int n) {
    int adam, rc, nt;
    CkptFile w, o;
    CkptState tmp;
    if ((rc = check_tensors(t, n, &adam)) != 0) return rc;
    for (int attempt = 1;; attempt++) {
        memset(&w, 0, sizeof w);
        memset(&o, 0, sizeof o);
        if ((rc = read_json(dir, &tmp, &w, &o, &nt)) != 0) return rc;
        if (ckpt_load_between) ckpt_load_between(dir);
        if ((rc = load_files(dir, &w, &o, nt, t, n, adam)) == 0) break;
        /* A run that trains meanwhile (a render, eval or view reading it) switches
         * checkpoint.json and deletes the files of the checkpoint before the previous
         * one: when checkpoint.json names other files now, read those. */
        if (attempt == 3) return rc;
        char msg[2048];
        snprintf(msg, sizeof msg, "%s", cn_errmsg());
        CkptState s2;
        CkptFile w2, o2;
        int nt2;
        memset(&w2, 0, sizeof w2);
        memset(&o2, 0, sizeof o2);
        if (read_json(dir, &s2, &w2, &o2, &nt2) != 0 || (same_file(&w, &w2) && same_file(&o, &o2)))
            return cn_err(rc, "%s", msg);
        cn_errclear();
    }
    *s = tmp;
    return 0;
}
