/* image.c - float framebuffer to bytes, and the numeric comparison the tests and benchmarks
 * use to say how far one image is from another. */
#include "image.h"

#include <math.h>

void img_to_u8_buf(const float *rgba, size_t n, int channels, uint8_t *out) {
    for (size_t i = 0; i < n; i++)
        for (int c = 0; c < channels; c++) out[i * channels + c] = img_to_u8(rgba[i * 4 + c]);
}

void img_compare(const float *a, const float *b, size_t n, img_diff *d) {
    double max_abs = 0, max_u8 = 0, se = 0;
    size_t worst = 0;
    for (size_t i = 0; i < n; i++)
        for (int c = 0; c < 4; c++) {
            double x = a[i * 4 + c], y = b[i * 4 + c];
            double e = fabs(x - y);
            if (!(e <= max_abs)) { /* also catches NaN: a NaN pixel is the worst */
                max_abs = isnan(e) ? INFINITY : e;
                worst = i;
            }
            double e8 = fabs((double)img_to_u8((float)x) - (double)img_to_u8((float)y));
            if (e8 > max_u8) max_u8 = e8;
            if (c < 3) se += e * e;
        }
    d->max_abs = max_abs;
    d->max_u8 = max_u8;
    d->rmse = n ? sqrt(se / (3.0 * (double)n)) : 0;
    d->psnr = d->rmse > 0 ? 20.0 * log10(1.0 / d->rmse) : INFINITY;
    d->worst = worst;
}
