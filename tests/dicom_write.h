/* dicom_write.h - a small DICOM Part-10 writer for the tests, by hand in C (no dcmtk), so that
 * what the loader reads through dcmtk is checked against an independent encoder.
 *
 * A file is: a 128-byte zero preamble, "DICM", the file meta group 0002 (explicit VR little
 * endian, with a correct group length and the TransferSyntaxUID), then the dataset in that
 * syntax, elements in ascending tag order, ending with PixelData. Syntaxes: explicit VR little
 * endian, implicit VR little endian, explicit VR big endian (group, element, length and binary
 * values big endian), RLE lossless (PS3.5 annex G: one fragment, PackBits segments per row,
 * most significant byte first) and JPEG lossless, process 14, selection value 1 (one fixed
 * Huffman table of 5-bit codes, no restart markers), both encapsulated in explicit little
 * endian with an empty offset table.
 *
 * Two levels: dw_slice_bytes()/dw_write_slice() write one file described field by field
 * (anything may be omitted or wrong, for error cases); dw_write_series() writes a whole vol as
 * a series, one file per z slice, so that loading the directory gives the volume back. All
 * functions are static inline (unused ones cost nothing), return 0 or -1 with err, and the
 * buffers they return belong to the caller (free()). Not thread-safe only in that each call
 * writes its own files. */
#ifndef COHRAY_TEST_DICOM_WRITE_H
#define COHRAY_TEST_DICOM_WRITE_H

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../core/volume.h"

typedef enum {
    DW_EXPLICIT_LE = 0,
    DW_IMPLICIT_LE,
    DW_EXPLICIT_BE,
    DW_RLE,
    DW_JPEG_LOSSLESS
} dw_syntax;

static const char *const dw_syntax_uid[] = {"1.2.840.10008.1.2.1", "1.2.840.10008.1.2",
                                            "1.2.840.10008.1.2.2", "1.2.840.10008.1.2.5",
                                            "1.2.840.10008.1.2.4.70"};
static const char *const dw_syntax_name[] = {"explicit-le", "implicit-le", "explicit-be", "rle",
                                             "jpeg-lossless"};

/* One file. Zero-initialise, then set what the file should hold; has_* == 0 omits that
 * attribute. */
typedef struct dw_slice {
    dw_syntax syntax;
    int rows, cols;             /* written as given */
    int bits_allocated;         /* 8 or 16 (others are written too, for error cases) */
    int bits_stored, high_bit;  /* 0: bits_allocated, bits_stored - 1 */
    int is_signed;              /* PixelRepresentation */
    const int32_t *stored;      /* rows*cols stored values, x fastest; each must fit the
                                   BitsStored range (signed: two's complement) */
    uint32_t high_junk;         /* pattern OR'ed into the bits above HighBit and below the
                                   stored ones (overlay bits of old files: must be ignored) */
    int samples_per_pixel;      /* 0: 1 */
    int frames;                 /* 0: no NumberOfFrames */
    const char *series_uid;     /* NULL: none */
    int instance, has_instance; /* InstanceNumber */
    double position[3];         /* ImagePositionPatient */
    double orientation[6];      /* ImageOrientationPatient: row then column cosines */
    int has_position, has_orientation;
    double spacing[2]; /* PixelSpacing: between rows, between columns */
    int has_spacing;
    double slope, intercept; /* RescaleSlope / RescaleIntercept */
    int has_rescale;
    double thickness, between; /* SliceThickness, SpacingBetweenSlices; 0: none */
    int no_pixel_data;
    size_t pixel_bytes_cut;  /* PixelData value this many bytes shorter than it should be
                                (uncompressed syntaxes; length field matches) */
    const char *xfer_uid;    /* NULL: the syntax's; else this TransferSyntaxUID is
                                written over data encoded as `syntax` (error cases) */
    const char *photometric; /* NULL: MONOCHROME2 */
    int series_number, has_series_number; /* SeriesNumber */
    const char *series_description;       /* NULL: none */
} dw_slice;

/* ---- a growing byte buffer ---- */

typedef struct {
    uint8_t *p;
    size_t n, cap;
    int oom;
} dw_buf;

static inline void dw_put(dw_buf *b, const void *src, size_t len) {
    if (b->oom) return;
    if (b->n + len > b->cap) {
        size_t cap = b->cap ? b->cap : 1024;
        while (cap < b->n + len) cap *= 2;
        uint8_t *p = (uint8_t *)realloc(b->p, cap);
        if (!p) {
            b->oom = 1;
            return;
        }
        b->p = p, b->cap = cap;
    }
    if (len) memcpy(b->p + b->n, src, len);
    b->n += len;
}
static inline void dw_u8(dw_buf *b, unsigned v) {
    uint8_t c = (uint8_t)v;
    dw_put(b, &c, 1);
}
static inline void dw_u16(dw_buf *b, unsigned v, int big) {
    uint8_t c[2] = {(uint8_t)(big ? v >> 8 : v), (uint8_t)(big ? v : v >> 8)};
    dw_put(b, c, 2);
}
static inline void dw_u32(dw_buf *b, uint32_t v, int big) {
    uint8_t c[4];
    for (int i = 0; i < 4; i++) c[big ? 3 - i : i] = (uint8_t)(v >> (8 * i));
    dw_put(b, c, 4);
}

/* ---- elements ---- */

/* How the dataset is encoded: explicit or implicit VR, byte order. */
typedef struct {
    int implicit, big;
} dw_enc;

static inline int dw_long_vr(const char *vr) {
    static const char *const l[] = {"OB", "OW", "OF", "OD", "OL", "SQ", "UN", "UT", "UC", "UR"};
    for (size_t i = 0; i < sizeof l / sizeof l[0]; i++)
        if (memcmp(vr, l[i], 2) == 0) return 1;
    return 0;
}

/* Tag, VR and length; the value follows (written by the caller in the right byte order). */
static inline void dw_head(dw_buf *b, dw_enc e, unsigned g, unsigned el, const char *vr,
                           uint32_t len) {
    dw_u16(b, g, e.big);
    dw_u16(b, el, e.big);
    if (e.implicit) {
        dw_u32(b, len, e.big);
    } else if (dw_long_vr(vr)) {
        dw_put(b, vr, 2);
        dw_u16(b, 0, e.big);
        dw_u32(b, len, e.big);
    } else {
        dw_put(b, vr, 2);
        dw_u16(b, len, e.big);
    }
}

/* A string value, padded to even length (UI with NUL, others with a space). */
static inline void dw_str(dw_buf *b, dw_enc e, unsigned g, unsigned el, const char *vr,
                          const char *s) {
    size_t n = strlen(s), pad = n & 1;
    dw_head(b, e, g, el, vr, (uint32_t)(n + pad));
    dw_put(b, s, n);
    if (pad) dw_u8(b, memcmp(vr, "UI", 2) == 0 ? 0 : ' ');
}

static inline void dw_us(dw_buf *b, dw_enc e, unsigned g, unsigned el, unsigned v) {
    dw_head(b, e, g, el, "US", 2);
    dw_u16(b, v, e.big);
}

/* One DS value in at most 16 characters, as precise as fits. */
static inline void dw_ds1(char out[24], double v) {
    for (int prec = 15; prec > 0; prec--) {
        snprintf(out, 24, "%.*g", prec, v);
        if (strlen(out) <= 16) return;
    }
}

/* n decimal strings joined by '\'. */
static inline void dw_ds(dw_buf *b, dw_enc e, unsigned g, unsigned el, const double *v, int n) {
    char s[24 * 8] = "", one[24];
    for (int i = 0; i < n; i++) {
        dw_ds1(one, v[i]);
        if (i) strcat(s, "\\");
        strcat(s, one);
    }
    dw_str(b, e, g, el, "DS", s);
}

static inline void dw_is(dw_buf *b, dw_enc e, unsigned g, unsigned el, long v) {
    char s[24];
    snprintf(s, sizeof s, "%ld", v);
    dw_str(b, e, g, el, "IS", s);
}

/* ---- pixel encodings ---- */

/* The bit pattern of stored value v in an allocated word: stored bits at
 * [high - stored + 1, high], junk elsewhere. */
static inline uint32_t dw_word(const dw_slice *s, int32_t v) {
    int alloc = s->bits_allocated, stored = s->bits_stored ? s->bits_stored : alloc;
    int high = s->high_bit ? s->high_bit : stored - 1;
    int shift = high - stored + 1;
    if (shift < 0) shift = 0; /* a HighBit below BitsStored-1 (an error case): low bits */
    uint32_t smask = stored >= 32 ? 0xffffffffu : (1u << stored) - 1;
    uint32_t amask = alloc >= 32 ? 0xffffffffu : (1u << alloc) - 1;
    uint32_t w = ((uint32_t)v & smask) << shift;
    return (w | (s->high_junk & ~(smask << shift))) & amask;
}

/* PackBits of n bytes (one row) into b. */
static inline void dw_packbits(dw_buf *b, const uint8_t *p, size_t n) {
    size_t i = 0;
    while (i < n) {
        size_t run = 1;
        while (i + run < n && run < 128 && p[i + run] == p[i]) run++;
        if (run >= 2) {
            dw_u8(b, 257 - run); /* -(run - 1) */
            dw_u8(b, p[i]);
            i += run;
        } else {
            size_t start = i++;
            while (i < n && i - start < 128 && !(i + 1 < n && p[i] == p[i + 1])) i++;
            dw_u8(b, i - start - 1);
            dw_put(b, p + start, i - start);
        }
    }
}

/* The RLE fragment of one frame: header, then one segment per byte of the sample, most
 * significant first, each row encoded on its own, each segment padded to even length. */
static inline void dw_rle(dw_buf *f, const dw_slice *s) {
    int nbytes = s->bits_allocated / 8;
    size_t cols = (size_t)s->cols, rows = (size_t)s->rows;
    dw_buf seg[2];
    memset(seg, 0, sizeof seg);
    uint8_t *row = (uint8_t *)malloc(cols ? cols : 1);
    if (!row) {
        f->oom = 1;
        return;
    }
    for (int k = 0; k < nbytes; k++) {
        int shift = 8 * (nbytes - 1 - k);
        for (size_t y = 0; y < rows; y++) {
            for (size_t x = 0; x < cols; x++)
                row[x] = (uint8_t)(dw_word(s, s->stored[y * cols + x]) >> shift);
            dw_packbits(&seg[k], row, cols);
        }
        if (seg[k].n & 1) dw_u8(&seg[k], 0);
    }
    free(row);
    uint32_t off = 64;
    dw_u32(f, (uint32_t)nbytes, 0);
    for (int i = 0; i < 15; i++) {
        dw_u32(f, i < nbytes ? off : 0, 0);
        if (i < nbytes) off += (uint32_t)seg[i].n;
    }
    for (int k = 0; k < nbytes; k++) {
        dw_put(f, seg[k].p, seg[k].n);
        if (seg[k].oom) f->oom = 1;
        free(seg[k].p);
    }
}

/* Bits for the JPEG entropy-coded segment, MSB first, 0xFF stuffed with 0x00. */
typedef struct {
    dw_buf *b;
    uint32_t acc;
    int nacc;
} dw_bits;

static inline void dw_bits_put(dw_bits *w, uint32_t v, int n) {
    for (int i = n - 1; i >= 0; i--) {
        w->acc = (w->acc << 1) | ((v >> i) & 1);
        if (++w->nacc == 8) {
            dw_u8(w->b, w->acc);
            if ((w->acc & 0xff) == 0xff) dw_u8(w->b, 0);
            w->acc = 0, w->nacc = 0;
        }
    }
}

/* JPEG lossless (process 14, predictor 1) of the stored values at precision P = BitsStored:
 * SOI, SOF3, DHT, SOS, data, EOI. The Huffman table codes difference categories 0..16 with
 * the 5-bit codes 0..16 (canonical: 17 codes of length 5). */
static inline void dw_jpeg(dw_buf *f, const dw_slice *s) {
    int P = s->bits_stored ? s->bits_stored : s->bits_allocated;
    uint32_t pmask = (1u << P) - 1;
    size_t cols = (size_t)s->cols, rows = (size_t)s->rows;
    static const uint8_t soi[] = {0xff, 0xd8};
    dw_put(f, soi, 2);
    dw_u16(f, 0xffc3, 1);
    dw_u16(f, 11, 1);
    dw_u8(f, (unsigned)P);
    dw_u16(f, (unsigned)rows, 1);
    dw_u16(f, (unsigned)cols, 1);
    dw_u8(f, 1), dw_u8(f, 1), dw_u8(f, 0x11), dw_u8(f, 0);
    dw_u16(f, 0xffc4, 1);
    dw_u16(f, 2 + 1 + 16 + 17, 1);
    dw_u8(f, 0x00);
    for (int len = 1; len <= 16; len++) dw_u8(f, len == 5 ? 17 : 0);
    for (int v = 0; v <= 16; v++) dw_u8(f, (unsigned)v);
    dw_u16(f, 0xffda, 1);
    dw_u16(f, 8, 1);
    dw_u8(f, 1), dw_u8(f, 1), dw_u8(f, 0x00);
    dw_u8(f, 1), dw_u8(f, 0), dw_u8(f, 0); /* Ss = predictor 1, Se = 0, Ah/Al = 0 */
    dw_bits w = {f, 0, 0};
    for (size_t y = 0; y < rows; y++)
        for (size_t x = 0; x < cols; x++) {
            uint32_t v = (uint32_t)s->stored[y * cols + x] & pmask, pred;
            if (x == 0 && y == 0)
                pred = 1u << (P - 1);
            else if (x == 0)
                pred = (uint32_t)s->stored[(y - 1) * cols] & pmask;
            else
                pred = (uint32_t)s->stored[y * cols + x - 1] & pmask;
            uint32_t d16 = (v - pred) & 0xffff;
            if (d16 == 0x8000) { /* category 16: no extra bits */
                dw_bits_put(&w, 16, 5);
                continue;
            }
            int32_t diff = d16 > 0x8000 ? (int32_t)d16 - 0x10000 : (int32_t)d16;
            uint32_t mag = (uint32_t)(diff < 0 ? -diff : diff);
            int cat = 0;
            while (mag >> cat) cat++;
            dw_bits_put(&w, (uint32_t)cat, 5);
            if (cat) dw_bits_put(&w, diff > 0 ? (uint32_t)diff : (uint32_t)(diff - 1), cat);
        }
    if (w.nacc) dw_bits_put(&w, 0xff, 8 - w.nacc); /* pad with 1 bits */
    dw_u16(f, 0xffd9, 1);
}

/* ---- files ---- */

/* The whole file in memory: *out (caller frees) and *len. */
static inline int dw_slice_bytes(const dw_slice *s, uint8_t **out, size_t *len, char err[256]) {
    dw_buf b = {0, 0, 0, 0};
    const dw_enc meta = {0, 0};
    dw_syntax sx = s->syntax;
    dw_enc e = {sx == DW_IMPLICIT_LE, sx == DW_EXPLICIT_BE};
    int encaps = sx == DW_RLE || sx == DW_JPEG_LOSSLESS;
    uint8_t pre[128];
    memset(pre, 0, sizeof pre);
    dw_put(&b, pre, sizeof pre);
    dw_put(&b, "DICM", 4);

    /* Group 0002 into its own buffer, for its length. */
    dw_buf m = {0, 0, 0, 0};
    static const uint8_t version[2] = {0, 1};
    const char *sop_class = "1.2.840.10008.5.1.4.1.1.2"; /* CT Image Storage */
    char sop_inst[64];
    snprintf(sop_inst, sizeof sop_inst, "1.2.826.0.1.3680043.2.1125.%u.%lld",
             (unsigned)s->instance & 0xffffu, llabs(llround(s->position[2] * 1000)) % 1000000);
    dw_head(&m, meta, 0x0002, 0x0001, "OB", 2);
    dw_put(&m, version, 2);
    dw_str(&m, meta, 0x0002, 0x0002, "UI", sop_class);
    dw_str(&m, meta, 0x0002, 0x0003, "UI", sop_inst);
    dw_str(&m, meta, 0x0002, 0x0010, "UI", s->xfer_uid ? s->xfer_uid : dw_syntax_uid[sx]);
    dw_str(&m, meta, 0x0002, 0x0012, "UI", "1.2.826.0.1.3680043.2.1125.1");
    dw_head(&b, meta, 0x0002, 0x0000, "UL", 4);
    dw_u32(&b, (uint32_t)m.n, 0);
    dw_put(&b, m.p, m.n);
    if (m.oom) b.oom = 1;
    free(m.p);

    dw_str(&b, e, 0x0008, 0x0016, "UI", sop_class);
    dw_str(&b, e, 0x0008, 0x0018, "UI", sop_inst);
    dw_str(&b, e, 0x0008, 0x0060, "CS", "CT");
    if (s->series_description) dw_str(&b, e, 0x0008, 0x103e, "LO", s->series_description);
    if (s->thickness != 0) dw_ds(&b, e, 0x0018, 0x0050, &s->thickness, 1);
    if (s->between != 0) dw_ds(&b, e, 0x0018, 0x0088, &s->between, 1);
    dw_str(&b, e, 0x0020, 0x000d, "UI", "1.2.826.0.1.3680043.2.1125.7");
    if (s->series_uid) dw_str(&b, e, 0x0020, 0x000e, "UI", s->series_uid);
    if (s->has_series_number) dw_is(&b, e, 0x0020, 0x0011, s->series_number);
    if (s->has_instance) dw_is(&b, e, 0x0020, 0x0013, s->instance);
    if (s->has_position) dw_ds(&b, e, 0x0020, 0x0032, s->position, 3);
    if (s->has_orientation) dw_ds(&b, e, 0x0020, 0x0037, s->orientation, 6);
    dw_us(&b, e, 0x0028, 0x0002, s->samples_per_pixel ? (unsigned)s->samples_per_pixel : 1);
    dw_str(&b, e, 0x0028, 0x0004, "CS", s->photometric ? s->photometric : "MONOCHROME2");
    if (s->frames) dw_is(&b, e, 0x0028, 0x0008, s->frames);
    dw_us(&b, e, 0x0028, 0x0010, (unsigned)s->rows);
    dw_us(&b, e, 0x0028, 0x0011, (unsigned)s->cols);
    if (s->has_spacing) dw_ds(&b, e, 0x0028, 0x0030, s->spacing, 2);
    int stored = s->bits_stored ? s->bits_stored : s->bits_allocated;
    dw_us(&b, e, 0x0028, 0x0100, (unsigned)s->bits_allocated);
    dw_us(&b, e, 0x0028, 0x0101, (unsigned)stored);
    dw_us(&b, e, 0x0028, 0x0102, (unsigned)(s->high_bit ? s->high_bit : stored - 1));
    dw_us(&b, e, 0x0028, 0x0103, (unsigned)s->is_signed);
    if (s->has_rescale) {
        dw_ds(&b, e, 0x0028, 0x1052, &s->intercept, 1);
        dw_ds(&b, e, 0x0028, 0x1053, &s->slope, 1);
    }

    if (!s->no_pixel_data) {
        size_t count = (size_t)s->rows * (size_t)s->cols;
        if (encaps) {
            dw_buf frag = {0, 0, 0, 0};
            if (sx == DW_RLE)
                dw_rle(&frag, s);
            else
                dw_jpeg(&frag, s);
            if (frag.n & 1) dw_u8(&frag, 0);
            dw_head(&b, e, 0x7fe0, 0x0010, "OB", 0xffffffffu);
            dw_head(&b, (dw_enc){1, 0}, 0xfffe, 0xe000, "", 0); /* empty offset table */
            dw_head(&b, (dw_enc){1, 0}, 0xfffe, 0xe000, "", (uint32_t)frag.n);
            dw_put(&b, frag.p, frag.n);
            dw_head(&b, (dw_enc){1, 0}, 0xfffe, 0xe0dd, "", 0);
            if (frag.oom) b.oom = 1;
            free(frag.p);
        } else {
            int wide = s->bits_allocated > 8;
            size_t bytes = count * (wide ? 2 : 1);
            bytes = s->pixel_bytes_cut < bytes ? bytes - s->pixel_bytes_cut : 0;
            size_t padded = bytes + (bytes & 1);
            dw_head(&b, e, 0x7fe0, 0x0010, wide ? "OW" : "OB", (uint32_t)padded);
            size_t written = 0;
            for (size_t i = 0; i < count && written < bytes; i++) {
                uint32_t w = dw_word(s, s->stored[i]);
                if (wide && written + 2 <= bytes) {
                    dw_u16(&b, w, e.big);
                    written += 2;
                } else {
                    dw_u8(&b, w);
                    written += 1;
                }
            }
            if (padded > bytes) dw_u8(&b, 0);
        }
    }
    if (b.oom) {
        free(b.p);
        snprintf(err, 256, "dicom_write: out of memory");
        return -1;
    }
    *out = b.p;
    *len = b.n;
    return 0;
}

static inline int dw_write_bytes(const char *path, const uint8_t *p, size_t len, char err[256]) {
    FILE *f = fopen(path, "wb");
    if (!f) {
        snprintf(err, 256, "%.200s: cannot create", path);
        return -1;
    }
    size_t w = len ? fwrite(p, 1, len, f) : 0;
    if (fclose(f) != 0 || w != len) {
        snprintf(err, 256, "%.200s: write failed", path);
        return -1;
    }
    return 0;
}

static inline int dw_write_slice(const char *path, const dw_slice *s, char err[256]) {
    uint8_t *p;
    size_t len;
    if (dw_slice_bytes(s, &p, &len, err) != 0) return -1;
    int rc = dw_write_bytes(path, p, len, err);
    free(p);
    return rc;
}

/* ---- a volume as a series ---- */

typedef struct dw_opts {
    dw_syntax syntax;
    int bits_stored;         /* 0: 8 for u8 volumes, 16 otherwise (16-bit words) */
    double slope, intercept; /* slope 0: no rescale attributes (1 and 0) */
    double row[3], col[3];   /* direction cosines; all zero: (1,0,0) and (0,1,0) */
    double origin[3];        /* ImagePositionPatient of z slice 0 */
    int is_signed;           /* PixelRepresentation 1 even when no stored value is negative */
    int high_bit;            /* 0: bits_stored - 1 */
    uint32_t high_junk;      /* see dw_slice */
    const int *file_of;      /* file number of z slice k (a permutation); NULL: k. The file is
                                <prefix>NNNN.dcm and its InstanceNumber the number + 1 */
    const char *series_uid;  /* NULL: a fixed UID */
    const char *prefix;      /* NULL: "im" */
    const double (*pos)[3];  /* NULL: slice k at origin + k*sz*normal; else slice k's position */
    const char *photometric; /* NULL: MONOCHROME2 (the values are written as they are) */
    int series_number;       /* 0: none */
    const char *series_description; /* NULL: none */
} dw_opts;

/* Writes v's z slices into dir (which must exist): the sample at (i, j, k) is stored as
 * (value - intercept) / slope, which must be an integer in the stored range (signed when asked
 * or when a stored value is negative). Slice k lies at origin + k*sz*normal,
 * normal = row x col; PixelSpacing is sy\sx. So dicom_load(dir) returns v's samples (in the
 * type its rules choose) and spacing. */
static inline int dw_write_series(const char *dir, const vol *v, const dw_opts *o, char err[256]) {
    dw_opts d;
    memset(&d, 0, sizeof d);
    if (!o) o = &d;
    double row[3] = {1, 0, 0}, col[3] = {0, 1, 0};
    if (o->row[0] || o->row[1] || o->row[2] || o->col[0] || o->col[1] || o->col[2])
        memcpy(row, o->row, sizeof row), memcpy(col, o->col, sizeof col);
    double n[3] = {row[1] * col[2] - row[2] * col[1], row[2] * col[0] - row[0] * col[2],
                   row[0] * col[1] - row[1] * col[0]};
    double slope = o->slope ? o->slope : 1, inter = o->slope ? o->intercept : 0;
    int alloc = v->type == VOL_U8 ? 8 : 16;
    int bits = o->bits_stored ? o->bits_stored : alloc;
    size_t plane = (size_t)v->nx * (size_t)v->ny, total = plane * (size_t)v->nz;
    int32_t *st = (int32_t *)malloc(total * sizeof *st);
    if (!st) {
        snprintf(err, 256, "dicom_write: out of memory");
        return -1;
    }
    int sgn = o->is_signed;
    for (size_t i = 0; i < total; i++) {
        double x = ((double)vol_at(v, i) - inter) / slope, r = floor(x + 0.5);
        if (fabs(x - r) > 1e-6) {
            snprintf(err, 256, "dicom_write: sample %zu = %g is not intercept + slope * integer", i,
                     (double)vol_at(v, i));
            free(st);
            return -1;
        }
        st[i] = (int32_t)r;
        if (r < 0) sgn = 1;
    }
    double lo = sgn ? -ldexp(1, bits - 1) : 0,
           hi = sgn ? ldexp(1, bits - 1) - 1 : ldexp(1, bits) - 1;
    for (size_t i = 0; i < total; i++)
        if (st[i] < lo || st[i] > hi) {
            snprintf(err, 256, "dicom_write: stored value %d does not fit %d %s bits", st[i], bits,
                     sgn ? "signed" : "unsigned");
            free(st);
            return -1;
        }
    int rc = 0;
    for (int k = 0; k < v->nz && rc == 0; k++) {
        int num = o->file_of ? o->file_of[k] : k;
        dw_slice s;
        memset(&s, 0, sizeof s);
        s.syntax = o->syntax;
        s.rows = v->ny, s.cols = v->nx;
        s.bits_allocated = alloc, s.bits_stored = bits, s.is_signed = sgn;
        s.high_bit = o->high_bit, s.high_junk = o->high_junk;
        s.stored = st + (size_t)k * plane;
        s.series_uid = o->series_uid ? o->series_uid : "1.2.826.0.1.3680043.2.1125.7.1";
        s.instance = num + 1, s.has_instance = 1;
        for (int c = 0; c < 3; c++)
            s.position[c] = o->pos ? o->pos[k][c] : o->origin[c] + k * v->sz * n[c];
        s.photometric = o->photometric;
        s.series_number = o->series_number, s.has_series_number = o->series_number != 0;
        s.series_description = o->series_description;
        memcpy(s.orientation, row, sizeof row);
        memcpy(s.orientation + 3, col, sizeof col);
        s.has_position = s.has_orientation = 1;
        s.spacing[0] = v->sy, s.spacing[1] = v->sx, s.has_spacing = 1;
        s.slope = slope, s.intercept = inter, s.has_rescale = o->slope != 0;
        char path[512];
        snprintf(path, sizeof path, "%s/%s%04d.dcm", dir, o->prefix ? o->prefix : "im", num);
        rc = dw_write_slice(path, &s, err);
    }
    free(st);
    return rc;
}

/* ---- a volume as one multi-frame (enhanced) file ---- */

/* Sequences and items of undefined length (PS3.5 7.5): the item tags have no VR in any syntax. */
static inline void dw_seq_begin(dw_buf *b, dw_enc e, unsigned g, unsigned el) {
    dw_head(b, e, g, el, "SQ", 0xffffffffu);
}
static inline void dw_item_begin(dw_buf *b, dw_enc e) {
    dw_head(b, (dw_enc){1, e.big}, 0xfffe, 0xe000, "", 0xffffffffu);
}
static inline void dw_item_end(dw_buf *b, dw_enc e) {
    dw_head(b, (dw_enc){1, e.big}, 0xfffe, 0xe00d, "", 0);
}
static inline void dw_seq_end(dw_buf *b, dw_enc e) {
    dw_head(b, (dw_enc){1, e.big}, 0xfffe, 0xe0dd, "", 0);
}

typedef struct dw_mf_opts {
    dw_syntax syntax;        /* DW_EXPLICIT_LE, DW_IMPLICIT_LE or DW_EXPLICIT_BE */
    double row[3], col[3];   /* direction cosines; all zero: (1,0,0) and (0,1,0) */
    double origin[3];        /* position of frame 0 (z slice 0) */
    const double (*pos)[3];  /* NULL: slice k at origin + k*sz*normal; else slice k's position */
    int orient_per_frame;    /* 1: PlaneOrientationSequence in each frame, else shared */
    double slope, intercept; /* slope 0: none written (1 and 0) */
    const int *frame_of;     /* frame number of z slice k (a permutation); NULL: k */
    const char *series_uid;  /* NULL: a fixed UID */
    int series_number;       /* 0: none */
    const char *photometric; /* NULL: MONOCHROME2 */
    int frames_claimed;      /* 0: nz; else NumberOfFrames written (error cases) */
    int per_frame_items;     /* 0: nz; else this many per-frame items (error cases) */
    int no_position;         /* 1: no PlanePositionSequence (error cases) */
} dw_mf_opts;

/* Writes v (u8: 8-bit words, others 16-bit; values (v - intercept) / slope, integers that fit)
 * as one Enhanced CT file with per-frame positions and shared (or per-frame) orientation,
 * pixel measures and rescale in the functional groups, so that dicom_load of its directory
 * gives v back. */
static inline int dw_multiframe_bytes(const vol *v, const dw_mf_opts *o, uint8_t **out,
                                      size_t *out_len, char err[256]) {
    double row[3] = {1, 0, 0}, col[3] = {0, 1, 0};
    if (o->row[0] || o->row[1] || o->row[2] || o->col[0] || o->col[1] || o->col[2])
        memcpy(row, o->row, sizeof row), memcpy(col, o->col, sizeof col);
    double n[3] = {row[1] * col[2] - row[2] * col[1], row[2] * col[0] - row[0] * col[2],
                   row[0] * col[1] - row[1] * col[0]};
    double slope = o->slope ? o->slope : 1, inter = o->slope ? o->intercept : 0;
    int wide = v->type != VOL_U8, sgn = 0;
    size_t plane = (size_t)v->nx * (size_t)v->ny, total = plane * (size_t)v->nz;
    int32_t *st = (int32_t *)malloc(total * sizeof *st);
    if (!st) {
        snprintf(err, 256, "dicom_write: out of memory");
        return -1;
    }
    for (size_t i = 0; i < total; i++) {
        st[i] = (int32_t)floor(((double)vol_at(v, i) - inter) / slope + 0.5);
        if (st[i] < 0) sgn = 1;
    }
    dw_enc e = {o->syntax == DW_IMPLICIT_LE, o->syntax == DW_EXPLICIT_BE};
    const dw_enc meta = {0, 0};
    dw_buf b = {0, 0, 0, 0}, m = {0, 0, 0, 0};
    uint8_t pre[128];
    memset(pre, 0, sizeof pre);
    dw_put(&b, pre, sizeof pre);
    dw_put(&b, "DICM", 4);
    static const uint8_t version[2] = {0, 1};
    const char *sop_class = "1.2.840.10008.5.1.4.1.1.2.1"; /* Enhanced CT Image Storage */
    dw_head(&m, meta, 0x0002, 0x0001, "OB", 2);
    dw_put(&m, version, 2);
    dw_str(&m, meta, 0x0002, 0x0002, "UI", sop_class);
    dw_str(&m, meta, 0x0002, 0x0003, "UI", "1.2.826.0.1.3680043.2.1125.9.1");
    dw_str(&m, meta, 0x0002, 0x0010, "UI", dw_syntax_uid[o->syntax]);
    dw_str(&m, meta, 0x0002, 0x0012, "UI", "1.2.826.0.1.3680043.2.1125.1");
    dw_head(&b, meta, 0x0002, 0x0000, "UL", 4);
    dw_u32(&b, (uint32_t)m.n, 0);
    dw_put(&b, m.p, m.n);
    if (m.oom) b.oom = 1;
    free(m.p);

    dw_str(&b, e, 0x0008, 0x0016, "UI", sop_class);
    dw_str(&b, e, 0x0008, 0x0018, "UI", "1.2.826.0.1.3680043.2.1125.9.1");
    dw_str(&b, e, 0x0008, 0x0060, "CS", "CT");
    dw_str(&b, e, 0x0020, 0x000d, "UI", "1.2.826.0.1.3680043.2.1125.7");
    dw_str(&b, e, 0x0020, 0x000e, "UI",
           o->series_uid ? o->series_uid : "1.2.826.0.1.3680043.2.1125.7.5");
    if (o->series_number) dw_is(&b, e, 0x0020, 0x0011, o->series_number);
    dw_is(&b, e, 0x0020, 0x0013, 1);
    dw_us(&b, e, 0x0028, 0x0002, 1);
    dw_str(&b, e, 0x0028, 0x0004, "CS", o->photometric ? o->photometric : "MONOCHROME2");
    dw_is(&b, e, 0x0028, 0x0008, o->frames_claimed ? o->frames_claimed : v->nz);
    dw_us(&b, e, 0x0028, 0x0010, (unsigned)v->ny);
    dw_us(&b, e, 0x0028, 0x0011, (unsigned)v->nx);
    dw_us(&b, e, 0x0028, 0x0100, wide ? 16 : 8);
    dw_us(&b, e, 0x0028, 0x0101, wide ? 16 : 8);
    dw_us(&b, e, 0x0028, 0x0102, wide ? 15 : 7);
    dw_us(&b, e, 0x0028, 0x0103, (unsigned)sgn);
    double orient[6] = {row[0], row[1], row[2], col[0], col[1], col[2]};
    double ps[2] = {v->sy, v->sx};
    /* Shared functional groups: orientation (unless per frame), pixel measures, rescale. */
    dw_seq_begin(&b, e, 0x5200, 0x9229);
    dw_item_begin(&b, e);
    if (!o->orient_per_frame) {
        dw_seq_begin(&b, e, 0x0020, 0x9116);
        dw_item_begin(&b, e);
        dw_ds(&b, e, 0x0020, 0x0037, orient, 6);
        dw_item_end(&b, e);
        dw_seq_end(&b, e);
    }
    dw_seq_begin(&b, e, 0x0028, 0x9110);
    dw_item_begin(&b, e);
    dw_ds(&b, e, 0x0018, 0x0050, &v->sz, 1);
    dw_ds(&b, e, 0x0028, 0x0030, ps, 2);
    dw_item_end(&b, e);
    dw_seq_end(&b, e);
    if (o->slope) {
        dw_seq_begin(&b, e, 0x0028, 0x9145);
        dw_item_begin(&b, e);
        dw_ds(&b, e, 0x0028, 0x1052, &inter, 1);
        dw_ds(&b, e, 0x0028, 0x1053, &slope, 1);
        dw_str(&b, e, 0x0028, 0x1054, "LO", "HU");
        dw_item_end(&b, e);
        dw_seq_end(&b, e);
    }
    dw_item_end(&b, e);
    dw_seq_end(&b, e);
    /* Per-frame functional groups: frame content and position (and orientation). Frame f holds
     * z slice k where frame_of[k] = f. */
    int items = o->per_frame_items ? o->per_frame_items : v->nz;
    int *slice_of = (int *)malloc((size_t)v->nz * sizeof(int));
    if (!slice_of) {
        free(st), free(b.p);
        snprintf(err, 256, "dicom_write: out of memory");
        return -1;
    }
    for (int k = 0; k < v->nz; k++) slice_of[o->frame_of ? o->frame_of[k] : k] = k;
    dw_seq_begin(&b, e, 0x5200, 0x9230);
    for (int f = 0; f < items; f++) {
        int k = slice_of[f % v->nz];
        dw_item_begin(&b, e);
        dw_seq_begin(&b, e, 0x0020, 0x9111);
        dw_item_begin(&b, e);
        dw_str(&b, e, 0x0020, 0x9056, "SH", "1");
        dw_head(&b, e, 0x0020, 0x9057, "UL", 4);
        dw_u32(&b, (uint32_t)(k + 1), e.big);
        dw_item_end(&b, e);
        dw_seq_end(&b, e);
        if (!o->no_position) {
            double p[3];
            for (int c = 0; c < 3; c++)
                p[c] = o->pos ? o->pos[k][c] : o->origin[c] + k * v->sz * n[c];
            dw_seq_begin(&b, e, 0x0020, 0x9113);
            dw_item_begin(&b, e);
            dw_ds(&b, e, 0x0020, 0x0032, p, 3);
            dw_item_end(&b, e);
            dw_seq_end(&b, e);
        }
        if (o->orient_per_frame) {
            dw_seq_begin(&b, e, 0x0020, 0x9116);
            dw_item_begin(&b, e);
            dw_ds(&b, e, 0x0020, 0x0037, orient, 6);
            dw_item_end(&b, e);
            dw_seq_end(&b, e);
        }
        dw_item_end(&b, e);
    }
    dw_seq_end(&b, e);
    /* The frames, in frame order. */
    size_t bytes = total * (wide ? 2 : 1);
    dw_head(&b, e, 0x7fe0, 0x0010, wide ? "OW" : "OB", (uint32_t)(bytes + (bytes & 1)));
    for (int f = 0; f < v->nz; f++) {
        const int32_t *px = st + (size_t)slice_of[f] * plane;
        for (size_t i = 0; i < plane; i++) {
            if (wide)
                dw_u16(&b, (uint32_t)px[i] & 0xffff, e.big);
            else
                dw_u8(&b, (uint32_t)px[i] & 0xff);
        }
    }
    if (bytes & 1) dw_u8(&b, 0);
    free(slice_of);
    free(st);
    if (b.oom) {
        free(b.p);
        snprintf(err, 256, "dicom_write: out of memory");
        return -1;
    }
    *out = b.p;
    *out_len = b.n;
    return 0;
}

static inline int dw_write_multiframe(const char *path, const vol *v, const dw_mf_opts *o,
                                      char err[256]) {
    uint8_t *p;
    size_t n;
    if (dw_multiframe_bytes(v, o, &p, &n, err) != 0) return -1;
    int rc = dw_write_bytes(path, p, n, err);
    free(p);
    return rc;
}

/* The slice the DICOM fuzz target pairs its input with (z = 0) and the shape of its seeds
 * (z = 1, any syntax): 8 x 8, 16-bit signed, BitsStored 12, rescale, position and orientation,
 * one series. px: 64 values, filled here. */
static inline dw_slice dw_fuzz_slice(dw_syntax sx, double z, int32_t px[64]) {
    for (int i = 0; i < 64; i++) px[i] = (i * 37) % 4096 - 2048;
    dw_slice s;
    memset(&s, 0, sizeof s);
    s.syntax = sx;
    s.rows = s.cols = 8;
    s.bits_allocated = 16, s.bits_stored = 12, s.is_signed = 1, s.stored = px;
    s.series_uid = "1.2.826.0.1.3680043.2.1125.7.9";
    s.instance = (int)z + 1, s.has_instance = 1;
    s.position[2] = z, s.has_position = 1;
    s.orientation[0] = s.orientation[4] = 1, s.has_orientation = 1;
    s.spacing[0] = s.spacing[1] = 0.5, s.has_spacing = 1;
    s.slope = 1, s.intercept = -1024, s.has_rescale = 1;
    return s;
}

#endif
