/* stack_load.h - image stacks into volumes: a directory of PNG/TIFF slices, or a multi-page
 * TIFF file, one image per z slice.
 *
 * What is a stack. A directory: every file in it named *.png, *.tif or *.tiff (any case, not
 * starting with '.', a regular file or a symlink to one inside the directory; a symlink that
 * leads out of it is an error, other entries are ignored) is one slice, in the natural order of
 * the names (digit runs compare as numbers: s2 before s10; names equal that way, such as s01
 * and s1, by strcmp). Each file must then hold a single image. A directory with one file, or a
 * .tif/.tiff path, is that file's pages. 2..VOL_MAX_DIM slices.
 *
 * What becomes a sample. All slices share width, height, channels and sample type, or the load
 * fails naming the odd file (and page) and both shapes. 8-bit -> VOL_U8, 16-bit -> VOL_U16,
 * signed 16-bit (TIFF) -> VOL_I16, 32-bit float (TIFF) -> VOL_F32; other depths and types
 * (1/4/12-bit, half, double, 32-bit integers) are errors. Grey+alpha: the grey, alpha dropped.
 * RGB(A): only if R == G == B in every pixel (grey saved as colour), and then R; colour slices
 * are not scalar data and fail. Axes: x = image columns, y = image rows in file order (row 0
 * first, whatever an Orientation tag says), z = slice order. Spacing is 1, 1, 1 (image files
 * carry none we trust; vol_load_opts.spacing replaces it).
 *
 * Image decoding is not done here: core/ knows no image library. A program registers a
 * stack_reader once at start-up (proto/encode.h: stack_set_reader(enc_stack_reader())), before
 * any load; until then every stack_load() fails with an error saying so. */
#ifndef COHRAY_STACK_LOAD_H
#define COHRAY_STACK_LOAD_H

/* proto/encode.cpp reads this header as C++, where progress.h (C11 _Atomic) does not compile:
 * C gets it, C++ only the struct's name (stack_load's prog is a struct vol_progress *). */
#ifdef __cplusplus
extern "C" {
#else
#include "progress.h"
#endif
#include "volume.h"

struct vol_progress;

/* One page of an image file, as the reader found it (stack_load decides what it accepts). */
typedef struct stack_image_info {
    int width, height; /* pixels per row, rows */
    int pages;         /* pages in the file (TIFF directories); 1 for PNG */
    int channels;      /* samples per pixel, interleaved: 1 grey, 2 grey+alpha, 3 RGB, 4 RGBA */
    int bytes;         /* bytes per sample as read(): 1, 2, 4 (or 8 for double) */
    int bits;          /* significant bits per sample: 8 and 16 for integers, 32 for float; less
                          than bytes*8 for packed depths (1, 4, 12 bits) */
    int is_float;      /* samples are IEEE floats */
    int is_signed;     /* integer samples are signed (two's complement) */
} stack_image_info;

/* Reads image files for stack_load(). One handle belongs to one load on one thread; different
 * handles may be used on different threads at once. Messages go into why[160] without the file
 * name (stack_load() puts "path: " in front). */
typedef struct stack_reader {
    /* Opens an image file. Returns a handle, or NULL with why. */
    void *(*open)(const char *path, char why[160]);
    /* Selects page `page` (0-based; pages need not be selected in order) and describes it.
     * Returns 0, or -1 with why (no such page, an unreadable directory, a layout the reader
     * cannot describe: deep or 3-D images, channels of different types). */
    int (*page)(void *file, int page, stack_image_info *info, char why[160]);
    /* The selected page's samples into dst: exactly width*height*channels*bytes bytes as `page`
     * described them, in the file's sample type and host byte order, pixels interleaved, rows top
     * first, nothing converted or rescaled. Returns 0, or -1 with why (truncated or corrupt). */
    int (*read)(void *file, void *dst, char why[160]);
    /* Releases the handle (NULL allowed). */
    void (*close)(void *file);
} stack_reader;

/* Registers the reader every later stack_load() uses (NULL: none). Call once at start-up, before
 * loads start; r must outlive them (a static table). The one global in core: an atomic pointer,
 * so a load on another thread sees either the old or the new reader. */
void stack_set_reader(const stack_reader *r);

/* 1 if path is a directory holding at least one slice file as defined above, or a regular file
 * (or a symlink to one) named .tif or .tiff (any case); else 0. Names and file types only: no
 * file is opened, so a probe can say 1 for a stack that then fails to load. */
int stack_probe(const char *path);

/* Loads the stack at path (a directory or an image file) into a finished volume the caller owns
 * (vol_free), or returns NULL with err ("path: problem", naming the file, and in a multi-page
 * file the page, counted from 0). prog (NULL ok) learns the total sample bytes once the first
 * slice is opened and gains each slice's bytes as it is read, so done == total at the end.
 * Thread-safe: loads of different stacks may run at once (each has its own reader handles). */
vol *stack_load(const char *path, struct vol_progress *prog, char err[256]);

#ifdef __cplusplus
}
#endif
#endif
