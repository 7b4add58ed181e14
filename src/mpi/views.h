/* views.h - render_views (src/render) over the ranks of an mpirun job: each rank
 * renders its share of the views that one rank would render, so the job writes the
 * same files as `clnerf render` alone. */
#ifndef CLNERF_PAR_VIEWS_H
#define CLNERF_PAR_VIEWS_H

#include "../render/render.h"
#include "../train/train.h"

/* render_views(r, s, outdir, with_gt, o) with the views shared out: the selection
 * (split, every, max_views) is made as render_views makes it, then rank k of K takes
 * the k-th contiguous share. Returns when every rank is done: 0, or the largest error
 * code of any rank (this rank's message recorded). One rank: render_views itself. */
int par_render_views(Run *r, const Scene *s, const char *outdir, int with_gt, const RenderSettings *o);

#endif
