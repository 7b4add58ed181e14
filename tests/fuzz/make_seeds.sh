#!/usr/bin/env bash
# tests/fuzz/make_seeds.sh - writes the hand-made seed inputs of every fuzz target
# into tests/fuzz/corpus/<target>/seed_* (the other corpus files are what libFuzzer
# found from these, merged with `make fuzz-merge`). The scene seeds name the
# fixture images that tests/fuzz/fuzz_scene.h creates (4x4 pixels); the checkpoint
# seed is the checkpoint.json that fuzz_checkpoint.c's set-up writes (its files'
# sizes and checksums). Needs ./clnerf (for the image seeds) and make fuzz-build.
set -eu
cd "$(dirname "$0")/../.."
C=tests/fuzz/corpus
mkdir -p $C/fuzz_scene_blender $C/fuzz_scene_klevr $C/fuzz_scene_transforms $C/fuzz_config \
         $C/fuzz_safetensors $C/fuzz_checkpoint $C/fuzz_image

# --- scenes -----------------------------------------------------------------------
M0='[[0.3829309987542562, 0.6186030210122618, -0.6860715360569707, -2.8121353331512204], [-0.9237769482905861, 0.25642799715555475, -0.2843955556645058, -1.1657075809787278], [-5.551115123125783e-17, 0.7426809440596239, 0.6696454400133744, 2.5948064867521814], [0.0, 0.0, 0.0, 1.0]]'
M1='[[0.9537178641882469, -0.09831917890252674, 0.2841752533000393, 1.1499242733553146], [0.3007029024273104, 0.31183189970814085, -0.9012983028921131, -3.64713247896821], [0.0, 0.9450366158960957, 0.32696451583567154, 1.1730723960623453], [0.0, 0.0, 0.0, 1.0]]'
M2='[[-0.9063637635656572, -0.2121181339655669, 0.3653910580981191, 1.48831246657824], [0.4224981989252703, -0.4550461770265699, 0.7838547369751657, 3.192800565779778], [-2.7755575615628914e-17, 0.8648345934434337, 0.5020568951658075, 1.8949803558306675]]'

B=$C/fuzz_scene_blender
printf '{"camera_angle_x": 0.7853981633974483, "frames": [{"file_path": "./r_0", "rotation": 0.0, "transform_matrix": %s}, {"file_path": "./r_1", "transform_matrix": %s}, {"file_path": "r_2.png", "transform_matrix": %s}]}\n' "$M0" "$M1" "$M2" >$B/seed_three
printf '{"camera_angle_x": 0.69, "frames": [{"file_path": "./r_0", "transform_matrix": %s}, {"file_path": "./r_3", "transform_matrix": %s}]}\n' "$M0" "$M1" >$B/seed_sizes
printf '{"camera_angle_x": 0.69, "frames": [{"file_path": "grey", "transform_matrix": %s}, {"file_path": "rgb.jpg", "transform_matrix": %s}]}\n' "$M0" "$M1" >$B/seed_channels
printf '{"camera_angle_x": 3.2, "frames": []}\n' >$B/seed_empty

K=$C/fuzz_scene_klevr
klevr() { # width height split_ids num_frames
  printf '{"metadata": {"width": %s, "height": %s, "num_frames": %s}, "camera": {"focal_length": 35.0, "sensor_width": 28.994949366116654, "positions": [[1.1499242733553146, -3.64713247896821, 1.1730723960623453], [1.48831246657824, 3.192800565779778, 1.8949803558306675], [-2.8121353331512204, -1.1657075809787278, 2.5948064867521814], [2.2550452487998833, -0.8197390812494124, 3.200437277082218], [2.0, 2.0, 2.0], [1.0, 3.0, 1.0], [3.0, 1.0, 1.0]], "quaternions": [[0.805064326580811, 0.573350121793925, 0.08824613261245846, 0.12390999953523091], [0.18751463581116823, 0.10796471448476248, 0.48715005167126885, 0.8460890667887799], [0.7597704317626453, 0.3379561959726907, -0.22574961704725222, -0.507515133790009], [0.7798102822161601, 0.25043243519948544, 0.1754299837100078, 0.5462635261167586], [1, 0, 0, 0], [0.5, 0.5, 0.5, 0.5], [0.5, -0.5, 0.5, 0.5]]}, "scene_boundaries": {"min": [-1.5, -1.5, -0.6], "max": [1.5, 1.5, 0.8]}, "split_ids": %s}\n' "$1" "$2" "$4" "$3"
}
klevr 4 4 '{"train": [2, 0], "val": [3], "test": [1]}' 7 >$K/seed_four
klevr 4 4 '{"train": [4, 0], "test": [1]}' 7 >$K/seed_altname
klevr 4 4 '{"train": [0, 5], "test": [1]}' 7 >$K/seed_sizes
klevr 4 4 '{"train": [0, 6], "test": [1]}' 7 >$K/seed_depthsize
klevr 8 8 '{"train": [0], "test": [1]}' 5 >$K/seed_wrongsize

T=$C/fuzz_scene_transforms
printf '{"fl_x": 4.0, "fl_y": 4.0, "cx": 2.0, "cy": 2.0, "w": 4, "h": 4, "aabb_scale": 4, "frames": [{"file_path": "images/f_0.png", "transform_matrix": %s}, {"file_path": "images/f_1", "transform_matrix": %s}, {"file_path": "./images/f_2.png", "transform_matrix": %s}]}\n' "$M0" "$M1" "$M2" >$T/seed_ngp
printf '{"camera_angle_x": 0.9, "near": 0.5, "far": 8, "train_filenames": ["images/f_0", "images/f_3.jpg"], "test_filenames": ["images/f_4"], "frames": [{"file_path": "images/f_0.png", "transform_matrix": %s}, {"file_path": "images/f_3.jpg", "fl_x": 5, "transform_matrix": %s}, {"file_path": "images/f_4", "transform_matrix": %s}]}\n' "$M0" "$M1" "$M2" >$T/seed_lists
printf '{"fl_x": 3.0, "aabb": [[-1, -1, -1], [1, 1, 1]], "frames": [{"file_path": "images/f_5.tif", "transform_matrix": %s}, {"file_path": "images/f_0.png", "w": 4, "h": 4, "camera_angle_y": 1.0, "transform_matrix": %s}]}\n' "$M0" "$M1" >$T/seed_aabb
printf '{"fl_x": 3.0, "scale": 0.5, "offset": [0.5, 0.5, 0.5], "aabb_scale": 2, "frames": [{"file_path": "images/f_0.png", "transform_matrix": %s}, {"file_path": "images/f_1.png", "transform_matrix": %s}]}\n' "$M0" "$M1" >$T/seed_scale

# --- configs ----------------------------------------------------------------------
for f in configs/*.txt; do cp "$f" $C/fuzz_config/seed_$(basename "$f" .txt); done
printf 'expname = "quoted"\nskips = 2, 5\nlrate = 1e-3 # a comment\nwhite_bkgd = yes\nN_rand=64\n\n# end\n' >$C/fuzz_config/seed_forms
printf 'datadir = data/scene#2\nno_such_key = 1\n' >$C/fuzz_config/seed_unknown

# --- safetensors --------------------------------------------------------------------
for f in tests/fixtures/*.safetensors; do cp "$f" $C/fuzz_safetensors/seed_$(basename "$f" .safetensors); done

# --- checkpoint: the set-up's own checkpoint.json (mode byte 0), and its weights file (mode 1)
make -s fuzz-build >/dev/null
FUZZ_KEEP=1 build-fuzz/fuzz_checkpoint -runs=1 >/dev/null 2>&1 || true
run=$(ls -d /dev/shm/clnerf-fuzz-*/run 2>/dev/null | xargs -r ls -dt | head -1)
{ printf '\x00'; cat "$run/checkpoint.json.orig"; } >$C/fuzz_checkpoint/seed_json
{ printf '\x01'; cat "$run"/weights_0*.safetensors; } >$C/fuzz_checkpoint/seed_weights
rm -rf "$(dirname "$run")"

# --- images: the first byte picks the extension (0 png, 1 jpg, 2 exr, 3 tif) -------------
tmp=$(mktemp -d)
./clnerf synth --out $tmp/k --format klevr --size 8 --views 3 --quiet
./clnerf synth --out $tmp/b --format blender --size 8 --views 4 --quiet
{ printf '\x00'; cat $tmp/k/rgba_00000.png; } >$C/fuzz_image/seed_png_rgba
{ printf '\x00'; cat $tmp/k/segmentation_00000.png; } >$C/fuzz_image/seed_png_seg
{ printf '\x03'; cat $tmp/k/depth_00000.tiff; } >$C/fuzz_image/seed_tiff_depth
exr=$(ls $tmp/b/test/*.exr | head -1)
{ printf '\x02'; cat "$exr"; } >$C/fuzz_image/seed_exr_depth
if command -v oiiotool >/dev/null; then
  oiiotool $tmp/k/rgba_00000.png --ch R,G,B -o $tmp/rgb.jpg
  oiiotool $tmp/k/rgba_00000.png -d uint16 -o $tmp/rgba16.png
  { printf '\x01'; cat $tmp/rgb.jpg; } >$C/fuzz_image/seed_jpg
  { printf '\x00'; cat $tmp/rgba16.png; } >$C/fuzz_image/seed_png16
fi
rm -rf "$tmp"

# --- the viewer's requests (fuzz_view_request: a request target, then a body) -------------
V=$C/fuzz_view_request
mkdir -p $V
VM='1,0,0,0,0,0.6,-0.8,-3.2,0,0.8,0.6,2.4,0,0,0,1'
VP='{"format": "clnerf-camera-path", "version": 1, "keyframes": true, "frames": [{"c2w": [[1,0,0,0],[0,0.6,-0.8,-3.2],[0,0.8,0.6,2.4],[0,0,0,1]], "w": 64, "h": 48, "fl_x": 50, "fl_y": 50, "cx": 32, "cy": 24}, {"c2w": [[1,0,0,0.5],[0,1,0,0],[0,0,1,4],[0,0,0,1]], "w": 64, "h": 48, "fl_x": 50, "fl_y": 50, "cx": 32, "cy": 24}]}'
printf '/api/frame?c2w=%s&w=400&h=400&fl_x=555.5&fl_y=555.5&cx=200&cy=200&mode=depth&scale=0&client=abc123&seq=7\n' "$VM" >$V/seed_frame
printf '/api/frame?c2w=%s&w=64&h=48&fl_x=5e1&fl_y=50&cx=32&cy=24&mode=rgb&scale=4&client=k&seq=0&token=00ff\n%s\n' "$VM" "$VP" >$V/seed_frame_path
printf '/api/path?name=my_path-1\n{"format": "clnerf-camera-path", "version": 1, "keyframes": false, "frames": [{"c2w": [[1,0,0,0],[0,1,0,0],[0,0,1,4]], "w": 8, "h": 8, "fl_x": 8, "fl_y": 8, "cx": 4, "cy": 4}]}' >$V/seed_path
printf '/%%2e%%2e/%%2e%%2e/etc/passwd?a=%%zz&b=+x+&&c=%%41\n' >$V/seed_traversal
printf '/api/frame?c2w=1,0,0,0,0,1,0,0,0,0,1,4&w=4097&h=1&fl_x=-1&fl_y=nan&cx=inf&cy=1e400&mode=x&mode=y\n{"frames": [1, 2]}' >$V/seed_bad
printf '/api/gt?cam=3&token=abcdef0123456789abcdef0123456789\n' >$V/seed_gt
printf '/?token=%%00\n[' >$V/seed_nul
echo "seeds written under $C"
