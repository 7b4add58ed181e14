/* synth.c - `clnerf synth`: writes the built-in procedural scene as a KLEVR, Blender
 * or nerfstudio transforms.json dataset, the last optionally through a lens
 * (src/scene/synth.h). */
#include <string.h>

#include "../cli/opt.h"
#include "../scene/synth.h"
#include "../util/util.h"
#include "cmd.h"

static SynthOpts g_o;
static unsigned char g_given[OPT_MAXROWS]; /* which options were given (opt_was_set) */
static const OptGroup groups[] = {{"options", synth_opt_defs, &g_o, g_given}};

void help_synth(FILE *f) {
    opt_help(f, "usage: clnerf synth --out DIR [--format klevr|blender|transforms|llff|colmap] [--scene objects|unbounded]\n"
                "                    [--rig orbit|forward]\n"
                "                    [--size N] [--views N] [--seed N]\n"
                "                    [--cameras METADATA.json] [--distortion k1,k2,p1,p2 | --fisheye k1,k2,k3,k4]\n"
                "Renders clnerf's procedural scene (spheres, boxes, a cylinder on a textured floor, specular\n"
                "highlights, shadows) with an analytic ray tracer and writes it laid out as the real datasets:\n"
                "  klevr:   metadata.json, rgba_%05d.png, depth_%05d.tiff (float distance along the ray),\n"
                "           segmentation_%05d.png; rays through pixel centres (+0.5)\n"
                "  blender: transforms_{train,val,test}.json, SPLIT/r_N.png (RGBA, transparent background),\n"
                "           SPLIT/r_N_depth.exr (float distance along the ray); rays as nerf-pytorch (no +0.5)\n"
                "  transforms: transforms.json (nerfstudio: fl_x.. w h, camera_model, k1.., aabb, split lists),\n"
                "           images/r_N.png (RGBA), images/r_N_depth.exr; rays through pixel centres (+0.5);\n"
                "           --distortion / --fisheye render through that lens (each pixel's ray undistorted)\n"
                "  llff:    poses_bounds.npy (N x 17 float64, LLFF's [down right back | t | H W focal] rows, near/far\n"
                "           = the least/greatest exact z-depth of each view), images/img_NNNN.png (RGB), images_2/4/8/\n"
                "           (rendered at that size), depth/img_NNNN.exr; forward-facing cameras; no pixel offset\n"
                "  colmap:  sparse/0/{cameras,images,points3D}.{bin,txt} (points3D: surface points seen by the cameras,\n"
                "           with their tracks), images/img_NNNN.png (RGB), depth/; pixel centres at +0.5; a lens too\n"
                "  llff and colmap hold out view i % 8 == 0 as their loaders do\n"
                "  --rig forward: an LLFF-style set (centres on a small patch of a plane, all looking about the same\n"
                "           way, 4:3 images, 50 degrees wide); orbit: 360 degrees around the scene\n"
                "  --scene unbounded: the objects inside a distant textured background sphere (radius 20, about 14x\n"
                "           the objects' radius 1.4; unlit, exact depth), opaque RGB images; transforms.json gets\n"
                "           aabb_scale 16 and the objects' box as aabb (the box the loader uses)\n"
                "Default cameras: an orbit of radius 4 around the scene (box [-1.5,1.5]^2 x [-0.6,0.8]).",
             groups, 1);
}

int cmd_synth(int argc, char **argv) {
    opt_defaults(groups, 1);
    CMD_PARSE(groups, 1, argc, argv, help_synth);
    if (g_o.cameras[0]) {
        /* with a camera file, size and views default to the file's */
        if (!opt_was_set(groups, 1, "size")) g_o.size = 0;
        if (!opt_was_set(groups, 1, "views")) g_o.views = 0;
    }
    if (!strcmp(g_o.scene, "unbounded") && !opt_was_set(groups, 1, "format"))
        snprintf(g_o.format, sizeof g_o.format, "transforms");
    int rc = synth_generate(&g_o);
    if (rc) cn_report();
    return rc;
}
