/* image.h - float RGBA framebuffers: conversion to 8 bits and numeric comparison.
 *
 * Pixels are linear RGBA floats, straight alpha, row 0 at the top (DESIGN.md "Pixels"). 8-bit
 * values are round(255 * clamp(v, 0, 1)), no gamma. All functions are pure and thread-safe. */
#ifndef COHRAY_IMAGE_H
#define COHRAY_IMAGE_H

#include <stddef.h>
#include <stdint.h>

static inline uint8_t img_to_u8(float v) {
    if (!(v > 0.0f)) return 0; /* also NaN */
    if (v >= 1.0f) return 255;
    return (uint8_t)((double)v * 255.0 + 0.5); /* in double: exact at half steps */
}

/* Converts n pixels of RGBA float to RGBA (channels = 4) or RGB (channels = 3) bytes. */
void img_to_u8_buf(const float *rgba, size_t n, int channels, uint8_t *out);

typedef struct img_diff {
    double max_abs; /* max |a - b| over all channels, float units ([0,1] scale) */
    double max_u8;  /* max |u8(a) - u8(b)| in 8-bit steps */
    double rmse;    /* over RGB */
    double psnr;    /* dB over RGB of the float values, peak 1; INFINITY when identical */
    size_t worst;   /* index of the pixel with max_abs */
} img_diff;

/* Compares two RGBA float images of n pixels. */
void img_compare(const float *a, const float *b, size_t n, img_diff *d);

#endif
