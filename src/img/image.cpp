/* image.cpp - the thin C++ shim over OpenImageIO behind image.h: float reads of
 * PNG (8/16-bit), JPEG, EXR and TIFF, header probes, atomic 8-bit PNG and float
 * EXR/TIFF writes (temp name with the same extension, then rename), and the exact
 * area-filter downscale. Alpha is kept unassociated (as stored in PNGs). Written files
 * hold no timestamp: the same pixels give the same bytes. */
#include <OpenImageIO/imageio.h>

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

// util.h is C11 (_Noreturn): spell it the C++ way while including it.
#define _Noreturn [[noreturn]]
extern "C" {
#include "../util/util.h"
}
#undef _Noreturn
#include "image.h"

using namespace OIIO;

// --- limits ----------------------------------------------------------------
static const int IMG_MAX_SIDE = 16384; // pixels per side
static const int IMG_MAX_CHANNELS = 16;

static int check_dims(const char *path, int w, int h, int c) {
    if (w <= 0 || h <= 0 || w > IMG_MAX_SIDE || h > IMG_MAX_SIDE)
        return cn_err(CN_EINPUT, "%s: image size %dx%d is outside 1..%d pixels per side", path, w, h,
                      IMG_MAX_SIDE);
    if (c <= 0 || c > IMG_MAX_CHANNELS)
        return cn_err(CN_EINPUT, "%s: image has %d channels (1..%d supported)", path, c, IMG_MAX_CHANNELS);
    return 0;
}

// One line of an OIIO message (they may span several lines).
static std::string one_line(std::string m) {
    for (char &ch : m)
        if (ch == '\n' || ch == '\r') ch = ' ';
    while (!m.empty() && m.back() == ' ') m.pop_back();
    return m.empty() ? std::string("unknown error") : m;
}

// --- reading ---------------------------------------------------------------
static ImageInput::unique_ptr open_input(const char *path) {
    ImageSpec config;
    config.attribute("oiio:UnassociatedAlpha", 1); // keep PNG/TIFF RGBA as stored
    auto in = ImageInput::open(path, &config);
    // A successful open may leave the messages of the readers tried before it in
    // OIIO's global error string, which would grow with every such file: drop them.
    if (in) (void)OIIO::geterror();
    return in;
}

static int open_error(const char *path) {
    if (cn_is_dir(path)) return cn_err(CN_EINPUT, "%s: is a directory, not an image", path);
    if (!cn_file_exists(path)) return cn_err(CN_EINPUT, "%s: image file not found", path);
    return cn_err(CN_EINPUT, "%s: cannot read image: %s", path, one_line(OIIO::geterror()).c_str());
}

extern "C" int img_probe(const char *path, int *w, int *h, int *c) {
    auto in = open_input(path);
    if (!in) return open_error(path);
    const ImageSpec &sp = in->spec();
    int rc = check_dims(path, sp.width, sp.height, sp.nchannels);
    if (!rc) {
        if (w) *w = sp.width;
        if (h) *h = sp.height;
        if (c) *c = sp.nchannels;
    }
    in->close();
    return rc;
}

extern "C" int img_read(const char *path, Image *out) {
    out->w = out->h = out->c = 0;
    out->px = NULL;
    auto in = open_input(path);
    if (!in) return open_error(path);
    const ImageSpec sp = in->spec();
    int rc = check_dims(path, sp.width, sp.height, sp.nchannels);
    if (rc) { in->close(); return rc; }
    size_t n = (size_t)sp.width * sp.height * sp.nchannels;
    float *px = (float *)cn_malloc(n * sizeof(float));
    if (!in->read_image(0, 0, 0, sp.nchannels, TypeDesc::FLOAT, px)) {
        std::string m = one_line(in->geterror());
        in->close();
        free(px);
        return cn_err(CN_EINPUT, "%s: cannot decode image: %s", path, m.c_str());
    }
    in->close();
    for (size_t i = 0; i < n; i++)
        if (!std::isfinite(px[i])) {
            free(px);
            return cn_err(CN_EINPUT, "%s: pixel value %zu is not finite", path, i);
        }
    out->w = sp.width;
    out->h = sp.height;
    out->c = sp.nchannels;
    out->px = px;
    return 0;
}

extern "C" void img_free(Image *im) {
    if (!im) return;
    free(im->px);
    im->px = NULL;
    im->w = im->h = im->c = 0;
}

// --- writing ---------------------------------------------------------------
// dir/.base.tmp.<pid><.ext>: same directory (rename stays on one file system),
// same extension (OIIO picks the format from it).
static std::string temp_name(const std::string &path) {
    size_t slash = path.find_last_of('/');
    std::string dir = slash == std::string::npos ? "" : path.substr(0, slash + 1);
    std::string base = slash == std::string::npos ? path : path.substr(slash + 1);
    size_t dot = base.find_last_of('.');
    std::string ext = dot == std::string::npos ? "" : base.substr(dot);
    std::string stem = dot == std::string::npos ? base : base.substr(0, dot);
    return dir + "." + stem + ".tmp." + std::to_string((long)getpid()) + ext;
}

static void sync_path(const char *p) {
    int fd = open(p, O_RDONLY);
    if (fd >= 0) {
        (void)fsync(fd);
        close(fd);
    }
}

static void set_channels(ImageSpec &sp, int c) {
    sp.channelnames.clear();
    sp.alpha_channel = -1;
    static const char *rgba[4] = {"R", "G", "B", "A"};
    if (c == 1) sp.channelnames.push_back("Y");
    else if (c == 2) { sp.channelnames = {"Y", "A"}; sp.alpha_channel = 1; }
    else
        for (int i = 0; i < c; i++) sp.channelnames.push_back(i < 4 ? rgba[i] : "C" + std::to_string(i));
    if (c == 4) sp.alpha_channel = 3;
    sp.attribute("oiio:UnassociatedAlpha", 1); // values are written as given
    // No wall-clock time in the file: OpenImageIO stamps TIFF (DateTime tag) and EXR
    // (capDate) with the current second unless DateTime is given, so the same pixels
    // written a second apart differed in one byte (issue 13: test_synth's "same seed,
    // same bytes" failed whenever two writes straddled a second). An empty DateTime
    // makes every file a function of its pixels alone.
    sp.attribute("DateTime", "");
}

/* zlib level of the PNGs: 3 instead of libpng's 6 halves the encoding (a 256x256 render
 * 21 -> 10 ms, its comparison sheet 35 -> 22 ms) for files about 5 % larger; the pixels
 * are the same. */
#define PNG_LEVEL 3

/* level: the PNG compression level (-1: the writer's default; other formats ignore it) */
static int write_atomic(const char *path, int w, int h, int c, TypeDesc fmt, const void *data, int level = -1) {
    if (w <= 0 || h <= 0 || w > IMG_MAX_SIDE || h > IMG_MAX_SIDE || c <= 0 || c > IMG_MAX_CHANNELS)
        return cn_err(CN_ERUNTIME, "%s: cannot write a %dx%dx%d image", path, w, h, c);
    std::string tmp = temp_name(path);
    auto out = ImageOutput::create(tmp);
    if (!out)
        return cn_err(CN_ERUNTIME, "%s: no image writer for this extension: %s", path,
                      one_line(OIIO::geterror()).c_str());
    ImageSpec sp(w, h, c, fmt);
    set_channels(sp, c);
    if (level >= 0) sp.attribute("png:compressionLevel", level);
    if (!out->open(tmp, sp)) {
        std::string m = one_line(out->geterror());
        return cn_err(CN_ERUNTIME, "%s: cannot create image file: %s", path, m.c_str());
    }
    bool ok = out->write_image(fmt, data);
    std::string m = ok ? "" : one_line(out->geterror());
    if (!out->close()) {
        if (ok) m = one_line(out->geterror());
        ok = false;
    }
    if (!ok) {
        unlink(tmp.c_str());
        return cn_err(CN_ERUNTIME, "%s: writing the image failed: %s", path, m.c_str());
    }
    sync_path(tmp.c_str());
    if (rename(tmp.c_str(), path) != 0) {
        int e = errno;
        unlink(tmp.c_str());
        return cn_err(CN_ERUNTIME, "%s: cannot rename from %s: %s", path, tmp.c_str(), strerror(e));
    }
    std::string sp_path(path);
    size_t slash = sp_path.find_last_of('/');
    sync_path(slash == std::string::npos ? "." : sp_path.substr(0, slash + 1).c_str());
    return 0;
}

extern "C" int img_write_png(const char *path, int w, int h, int c, const float *px) {
    if (c != 1 && c != 3 && c != 4)
        return cn_err(CN_ERUNTIME, "%s: PNG writes take 1, 3 or 4 channels, not %d", path, c);
    if (w <= 0 || h <= 0 || w > IMG_MAX_SIDE || h > IMG_MAX_SIDE)
        return cn_err(CN_ERUNTIME, "%s: cannot write a %dx%d image", path, w, h);
    size_t n = (size_t)w * h * c;
    std::vector<unsigned char> b(n);
    for (size_t i = 0; i < n; i++) {
        float v = px[i];
        v = v > 0.0f ? (v < 1.0f ? v : 1.0f) : 0.0f; // NaN -> 0
        b[i] = (unsigned char)lrintf(v * 255.0f);
    }
    return write_atomic(path, w, h, c, TypeDesc::UINT8, b.data(), PNG_LEVEL);
}

extern "C" int img_write_float(const char *path, int w, int h, int c, const float *px) {
    return write_atomic(path, w, h, c, TypeDesc::FLOAT, px);
}

// --- downscale -------------------------------------------------------------
// Exact box average over factor x factor blocks (accumulated in double), so a
// known pattern gives known means; ImageBufAlgo::resize's box filter is defined
// by filter width in output pixels and does not promise bit-exact block means.
extern "C" int img_downscale(const Image *in, int factor, Image *out) {
    out->w = out->h = out->c = 0;
    out->px = NULL;
    if (factor < 1) return cn_err(CN_EINPUT, "downscale: factor %d must be >= 1", factor);
    if (in->w % factor || in->h % factor)
        return cn_err(CN_EINPUT, "downscale: %dx%d is not divisible by %d", in->w, in->h, factor);
    int w = in->w / factor, h = in->h / factor, c = in->c;
    float *px = (float *)cn_malloc((size_t)w * h * c * sizeof(float));
    double inv = 1.0 / ((double)factor * factor);
    std::vector<double> acc(c);
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            std::fill(acc.begin(), acc.end(), 0.0);
            for (int dy = 0; dy < factor; dy++) {
                const float *row = in->px + ((size_t)(y * factor + dy) * in->w + (size_t)x * factor) * c;
                for (int dx = 0; dx < factor; dx++)
                    for (int k = 0; k < c; k++) acc[k] += row[dx * c + k];
            }
            float *o = px + ((size_t)y * w + x) * c;
            for (int k = 0; k < c; k++) o[k] = (float)(acc[k] * inv);
        }
    out->w = w;
    out->h = h;
    out->c = c;
    out->px = px;
    return 0;
}
