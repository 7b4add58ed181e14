/* views.c - see views.h. */
#include "views.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../util/util.h"
#include "par.h"

int par_render_views(Run *r, const Scene *s, const char *outdir, int with_gt, const RenderSettings *o) {
    int K = par_size();
    if (K <= 1) return render_views(r, s, outdir, with_gt, o);
    int split = -1;
    for (int k = 0; k < NSPLIT; k++)
        if (o->split && !strcmp(o->split, split_names[k])) split = k;
    /* the views render_views would render, in its order */
    int *sel = cn_malloc((size_t)(s->ncam + 1) * sizeof *sel);
    int n = with_gt && split < 0 ? 0 : scene_pick(s, with_gt ? split : -1, o->every, o->max_views, sel);
    long lo, hi;
    par_share(n, par_rank(), K, &lo, &hi);
    int rc = 0;
    if (!s->ncam || (with_gt && split < 0) || n == 0) {
        rc = render_views(r, s, outdir, with_gt, o); /* its own error, on every rank */
    } else if (hi > lo) {
        Scene sub = *s; /* this rank's cameras only (pixels shared with s, not freed here) */
        sub.cams = cn_malloc((size_t)(hi - lo) * sizeof *sub.cams);
        sub.ncam = (int)(hi - lo);
        memset(sub.count, 0, sizeof sub.count);
        for (long j = lo; j < hi; j++) {
            sub.cams[j - lo] = s->cams[sel[j]];
            sub.count[s->cams[sel[j]].split]++;
        }
        RenderSettings so = *o;
        so.every = 1;
        so.max_views = 0;
        printf("rank %d of %d: views %ld..%ld of %d\n", par_rank(), K, lo + 1, hi, n);
        rc = render_views(r, &sub, outdir, with_gt, &so);
        free(sub.cams);
    }
    free(sel);
    par_watch(0); /* the ranks finish their shares at their own pace */
    int all = par_max_int(rc, "the views' end");
    par_watch(1);
    if (all && !rc) return cn_err(all, "rank %d: another rank failed to render its views", par_rank());
    if (!all && par_rank() == 0) printf("%d views rendered by %d ranks into %s\n", n, K, outdir);
    return all;
}
