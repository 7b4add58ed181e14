/* live.h - the viewer during training (`clnerf train --view`): a step hook that feeds
 * the live curve and renders queued frames between steps with the current weights,
 * within a share of the training time (a token bucket: each step earns share x its
 * duration, rendering spends it; nothing is rendered, and almost nothing done, while
 * no page is open). */
#ifndef CLNERF_VIEW_LIVE_H
#define CLNERF_VIEW_LIVE_H

#include "../train/train.h"
#include "server.h"

typedef struct VwLive VwLive;

/* Starts the server (prints its URL). share: the most of the training time the viewer
 * may take (0.12 if <= 0). 0 or an error code with a recorded message. */
int vw_live_start(VwLive **out, const VwServerOpts *so, double share);
/* TrainOpts.step_hook (arg: the VwLive). */
void vw_live_hook(void *arg, const TrainHookInfo *info);
/* Stops the server and prints what the viewer cost. */
void vw_live_stop(VwLive *lv);

#endif
