/* seedgen.c - writes the fuzzers' seed corpus: small valid files of each format (no binary
 * fixtures in git). Usage: seedgen CORPUS_DIR DATA_DIR - CORPUS_DIR/<target>/ gets the seeds;
 * DATA_DIR gets the data file the detached NRRD header names (by absolute path, since the
 * fuzzer loads headers from a temp directory). */
#include <limits.h>
#include <nifti1.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <zlib.h>

#include "../dicom_write.h"

static const char *corpus;

static void put(const char *target, const char *name, const void *a, size_t na, const void *b,
                size_t nb) {
    char p[PATH_MAX];
    snprintf(p, sizeof p, "%s/%s/%s", corpus, target, name);
    FILE *f = fopen(p, "wb");
    if (!f || fwrite(a, 1, na, f) != na || (nb && fwrite(b, 1, nb, f) != nb) || fclose(f)) {
        perror(p);
        exit(1);
    }
}

static void puts2(const char *target, const char *name, const char *text) {
    put(target, name, text, strlen(text), NULL, 0);
}

/* zlib (gzip = 0) or gzip (gzip = 1) stream of src into out; returns its length. */
static size_t deflate_to(const uint8_t *src, size_t n, uint8_t *out, size_t cap, int gzip) {
    z_stream z;
    memset(&z, 0, sizeof z);
    if (deflateInit2(&z, 9, Z_DEFLATED, gzip ? 31 : 15, 8, Z_DEFAULT_STRATEGY) != Z_OK) exit(1);
    z.next_in = (Bytef *)src;
    z.avail_in = (uInt)n;
    z.next_out = out;
    z.avail_out = (uInt)cap;
    if (deflate(&z, Z_FINISH) != Z_STREAM_END) exit(1);
    size_t len = z.total_out;
    deflateEnd(&z);
    return len;
}

/* ---- image stacks: tiny PNG and TIFF files written by hand ---- */

static void be32(uint8_t *p, uint32_t v) {
    p[0] = (uint8_t)(v >> 24), p[1] = (uint8_t)(v >> 16), p[2] = (uint8_t)(v >> 8),
    p[3] = (uint8_t)v;
}

/* A PNG chunk: length, type, data, CRC over type and data. */
static size_t png_chunk(uint8_t *out, const char *type, const uint8_t *d, size_t n) {
    be32(out, (uint32_t)n);
    memcpy(out + 4, type, 4);
    if (n) memcpy(out + 8, d, n);
    be32(out + 8 + n, (uint32_t)crc32(0, out + 4, (uInt)(n + 4)));
    return n + 12;
}

/* A w x h grey PNG of `bits` (8 or 16) from a ramp, filter 0 on every row. */
static void seed_png(const char *name, int w, int h, int bits) {
    uint8_t raw[1024], z[1200], out[2048];
    size_t rn = 0, bpp = (size_t)bits / 8;
    for (int y = 0; y < h; y++) {
        raw[rn++] = 0;
        for (int x = 0; x < w; x++)
            for (size_t b = 0; b < bpp; b++) raw[rn++] = (uint8_t)((x * 40 + y * 17) >> (8 * b));
    }
    size_t zn = deflate_to(raw, rn, z, sizeof z, 0);
    uint8_t ihdr[13];
    be32(ihdr, (uint32_t)w), be32(ihdr + 4, (uint32_t)h);
    ihdr[8] = (uint8_t)bits, ihdr[9] = 0, ihdr[10] = ihdr[11] = ihdr[12] = 0;
    size_t n = 0;
    memcpy(out, "\x89PNG\r\n\x1a\n", 8);
    n = 8;
    n += png_chunk(out + n, "IHDR", ihdr, 13);
    n += png_chunk(out + n, "IDAT", z, zn);
    n += png_chunk(out + n, "IEND", NULL, 0);
    put("stack", name, out, n, NULL, 0);
}

static void le16(uint8_t *p, unsigned v) {
    p[0] = (uint8_t)v, p[1] = (uint8_t)(v >> 8);
}
static void le32(uint8_t *p, uint32_t v) {
    le16(p, v & 0xffff), le16(p + 2, v >> 16);
}

/* A little-endian classic TIFF of `pages` uncompressed grey w x h pages of `bits` (8 or 16),
 * sample format `fmt` (1 unsigned, 2 signed); each page: its IFD, then its pixels. */
static void seed_tiff(const char *name, int w, int h, int bits, int fmt, int pages) {
    uint8_t out[4096];
    memcpy(out, "II*\0", 4);
    size_t n = 8, bpp = (size_t)bits / 8, img = (size_t)w * h * bpp;
    le32(out + 4, 8);
    for (int pg = 0; pg < pages; pg++) {
        const int ntag = 10;
        size_t ifd = n, pix = ifd + 2 + 12 * ntag + 4;
        const unsigned tags[10][3] = {{256, 3, (unsigned)w},
                                      {257, 3, (unsigned)h},
                                      {258, 3, (unsigned)bits},
                                      {259, 3, 1},
                                      {262, 3, 1},
                                      {273, 4, (unsigned)pix},
                                      {277, 3, 1},
                                      {278, 3, (unsigned)h},
                                      {279, 4, (unsigned)img},
                                      {339, 3, (unsigned)fmt}};
        le16(out + ifd, ntag);
        for (int t = 0; t < ntag; t++) {
            uint8_t *e = out + ifd + 2 + 12 * t;
            le16(e, tags[t][0]), le16(e + 2, tags[t][1]), le32(e + 4, 1);
            if (tags[t][1] == 3)
                le16(e + 8, tags[t][2]), le16(e + 10, 0);
            else
                le32(e + 8, tags[t][2]);
        }
        size_t next = pix + img + (img & 1);
        le32(out + ifd + 2 + 12 * ntag, pg + 1 < pages ? (uint32_t)next : 0);
        for (size_t i = 0; i < img; i++) out[pix + i] = (uint8_t)(i * 29 + pg * 7);
        if (img & 1) out[pix + img] = 0;
        n = next;
    }
    put("stack", name, out, n, NULL, 0);
}

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: seedgen CORPUS_DIR DATA_DIR\n");
        return 2;
    }
    corpus = argv[1];
    char rp[PATH_MAX];
    if (!realpath(argv[2], rp)) {
        perror(argv[2]);
        return 1;
    }

    /* 3x3x2 samples: u8 and u16 (little endian) ramps. */
    uint8_t u8[18], u16le[36], u16be[36], z[256];
    for (int i = 0; i < 18; i++) {
        u8[i] = (uint8_t)(i * 13);
        u16le[2 * i] = (uint8_t)(i * 97), u16le[2 * i + 1] = (uint8_t)i;
        u16be[2 * i] = (uint8_t)i, u16be[2 * i + 1] = (uint8_t)(i * 97);
    }
    float f32[18];
    for (int i = 0; i < 18; i++) f32[i] = (float)i * 0.5f - 3.0f;

    /* ---- NRRD ---- */
    const char *nh = "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 3 3 2\n"
                     "spacings: 1 1 2\nencoding: raw\n\n";
    put("nrrd", "raw_u8.nrrd", nh, strlen(nh), u8, sizeof u8);
    nh = "NRRD0005\ntype: unsigned short\ndimension: 3\nsizes: 3 3 2\nendian: big\n"
         "space: left-posterior-superior\n"
         "space directions: (1,0,0) (0,1.5,0) (0,0,2)\nspace origin: (0,0,0)\n"
         "encoding: gzip\n\n";
    size_t zn = deflate_to(u16be, sizeof u16be, z, sizeof z, 1);
    put("nrrd", "gzip_u16be.nrrd", nh, strlen(nh), z, zn);
    /* Placements: an oblique grid in RAS with an origin; a left-handed space. */
    nh = "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 3 3 2\nspace: right-anterior-superior\n"
         "space directions: (0.8,0.6,0) (-0.6,0.8,0) (0,0.1,2)\nspace origin: (-10,20.5,3)\n"
         "encoding: raw\n\n";
    put("nrrd", "oblique_ras.nrrd", nh, strlen(nh), u8, sizeof u8);
    nh = "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 3 3 2\nspace: 3D-left-handed\n"
         "space directions: (1,0,0) (0,1,0) (0,0,1)\nencoding: raw\n\n";
    put("nrrd", "lefthanded.nrrd", nh, strlen(nh), u8, sizeof u8);
    nh = "NRRD0004\ntype: float\ndimension: 4\nsizes: 1 3 3 2\nencoding: ascii\n\n";
    {
        char txt[512];
        size_t n = 0;
        for (int i = 0; i < 18; i++) n += (size_t)snprintf(txt + n, sizeof txt - n, "%g ", f32[i]);
        put("nrrd", "ascii_f32.nrrd", nh, strlen(nh), txt, n);
    }
    nh = "NRRD0004\ntype: short\ndimension: 3\nsizes: 3 3 2\nencoding: hex\nendian: little\n"
         "byte skip: 0\n\n";
    {
        char hex[80];
        for (int i = 0; i < 36; i++) snprintf(hex + 2 * i, 3, "%02x", u16le[i]);
        put("nrrd", "hex_i16.nrrd", nh, strlen(nh), hex, 72);
    }
    {
        char dp[PATH_MAX + 16], hdr[PATH_MAX + 256];
        snprintf(dp, sizeof dp, "%s/vol_u16le.raw", rp);
        FILE *f = fopen(dp, "wb");
        if (!f || fwrite(u16le, 1, sizeof u16le, f) != sizeof u16le || fclose(f)) {
            perror(dp);
            return 1;
        }
        snprintf(hdr, sizeof hdr,
                 "NRRD0004\ntype: ushort\ndimension: 3\nsizes: 3 3 2\nendian: little\n"
                 "encoding: raw\nline skip: 0\ndata file: %s\n",
                 dp);
        puts2("nrrd", "detached_u16.nrrd", hdr);
    }

    /* ---- MetaImage (.mha, LOCAL) ---- */
    const char *mh = "ObjectType = Image\nNDims = 3\nDimSize = 3 3 2\nElementSpacing = 1 1 2\n"
                     "ElementType = MET_UCHAR\nElementDataFile = LOCAL\n";
    put("mhd", "raw_u8.mha", mh, strlen(mh), u8, sizeof u8);
    zn = deflate_to(u16le, sizeof u16le, z, sizeof z, 0);
    {
        char hdr[512];
        snprintf(hdr, sizeof hdr,
                 "ObjectType = Image\nNDims = 3\nBinaryData = True\n"
                 "BinaryDataByteOrderMSB = False\nCompressedData = True\n"
                 "CompressedDataSize = %zu\nTransformMatrix = 1 0 0 0 1 0 0 0 1\n"
                 "Offset = 0 0 0\nElementSpacing = 0.5 0.5 1\nDimSize = 3 3 2\n"
                 "ElementType = MET_USHORT\nElementDataFile = LOCAL\n",
                 zn);
        put("mhd", "zlib_u16.mha", hdr, strlen(hdr), z, zn);
    }
    /* A rotated, mirrored placement, its origin under both names, an orientation that
     * disagrees. */
    mh = "ObjectType = Image\nNDims = 3\nTransformMatrix = 0 1 0 1 0 0 0 0 -1\n"
         "Offset = 1.5 -2 7\nPosition = 1.5 -2 7\nAnatomicalOrientation = LPS\n"
         "ElementSpacing = 1 1 2\nDimSize = 3 3 2\nElementType = MET_UCHAR\n"
         "ElementDataFile = LOCAL\n";
    put("mhd", "placed_u8.mha", mh, strlen(mh), u8, sizeof u8);
    mh = "NDims = 4\nDimSize = 3 3 2 1\nElementByteOrderMSB = False\nElementType = MET_FLOAT\n"
         "HeaderSize = -1\nElementDataFile = LOCAL\n";
    put("mhd", "tail_f32.mha", mh, strlen(mh), f32, sizeof f32);

    /* ---- NIfTI-1 single file (.nii): 348-byte header, 4-byte extender, data at 352 ---- */
    {
        nifti_1_header h;
        memset(&h, 0, sizeof h);
        h.sizeof_hdr = 348;
        h.dim[0] = 3, h.dim[1] = 3, h.dim[2] = 3, h.dim[3] = 2;
        for (int i = 4; i < 8; i++) h.dim[i] = 1;
        h.datatype = DT_UINT8, h.bitpix = 8;
        h.pixdim[0] = 1, h.pixdim[1] = 1, h.pixdim[2] = 1, h.pixdim[3] = 2;
        h.vox_offset = 352;
        h.qform_code = 1, h.quatern_d = 0;
        memcpy(h.magic, "n+1", 4);
        uint8_t buf[352 + 72];
        memset(buf, 0, sizeof buf);
        memcpy(buf, &h, 348);
        memcpy(buf + 352, u8, sizeof u8);
        put("nifti", "u8.nii", buf, 352 + sizeof u8, NULL, 0);
        h.datatype = DT_INT16, h.bitpix = 16, h.scl_slope = 1, h.scl_inter = -1024;
        memcpy(buf, &h, 348);
        memcpy(buf + 352, u16le, sizeof u16le);
        put("nifti", "i16_scaled.nii", buf, 352 + sizeof u16le, NULL, 0);
        h.datatype = DT_FLOAT32, h.bitpix = 32, h.scl_slope = 0, h.scl_inter = 0;
        memcpy(buf, &h, 348);
        memcpy(buf + 352, f32, sizeof f32);
        put("nifti", "f32.nii", buf, 352 + sizeof f32, NULL, 0);
        /* An oblique sform beside a mirrored qform (qfac -1): the sform is used. */
        h.datatype = DT_UINT8, h.bitpix = 8;
        h.sform_code = 2;
        float sx[4] = {0.8f, -0.6f, 0, -5}, sy[4] = {0.6f, 0.8f, 0, 7}, sz[4] = {0, 0.2f, 2, 1};
        memcpy(h.srow_x, sx, sizeof sx), memcpy(h.srow_y, sy, sizeof sy);
        memcpy(h.srow_z, sz, sizeof sz);
        h.qform_code = 1, h.quatern_b = 0.2f, h.quatern_c = 0.1f, h.quatern_d = 0.3f;
        h.pixdim[0] = -1;
        memcpy(buf, &h, 348);
        memcpy(buf + 352, u8, sizeof u8);
        put("nifti", "sform_qform.nii", buf, 352 + sizeof u8, NULL, 0);
    }

    /* ---- requests ---- */
    puts2("request", "min.json",
          "{\"volume\": \"phantom:tangent\", \"width\": 64, \"height\": 64, \"materials\":"
          " [{\"range\": [0, 1], \"color\": [1, 1, 1], \"extinction\": 1}]}");
    puts2("request", "full.json",
          "{\"volume\": \"phantom:tangent:128\", \"width\": 512, \"height\": 512,\n"
          " \"camera\": {\"projection\": \"perspective\", \"azimuth\": 30, \"elevation\": 20,"
          " \"roll\": 0, \"zoom\": 1, \"fov\": 30},\n"
          " \"materials\": [{\"range\": [30, 100], \"color\": [0.2, 0.4, 1.0], \"extinction\":"
          " 0.02},\n {\"range\": [100, 255], \"color\": [1.0, 0.9, 0.6], \"opacity\": 0.18}],\n"
          " \"background\": [0, 0, 0, 1], \"algorithm\": \"coherent\", \"split\": \"exact\",\n"
          " \"step\": 0.5, \"tile_rows\": 8, \"format\": \"png\", \"quality\": 90}");
    puts2("request", "view.json",
          "{\"volume\": \"mri-head\", \"width\": 8, \"height\": 8, \"camera\": {\"view\":"
          " \"superior\", \"azimuth\": 10, \"roll\": -5}, \"materials\": [{\"range\": [0, 1],"
          " \"color\": [1, 1, 1], \"extinction\": 1}]}");
    puts2("request", "eye_noup.json",
          "{\"volume\": \"mri-head\", \"width\": 8, \"height\": 8, \"camera\": {\"eye\":"
          " [300, 17, 1], \"center\": [0, 17, 1]}, \"materials\": [{\"range\": [0, 1],"
          " \"color\": [1, 1, 1], \"extinction\": 1}]}");
    puts2("request", "eye.json",
          "{\"volume\": \"ct.nrrd\", \"width\": 32, \"height\": 16, \"camera\": {\"eye\": [1,2,3],"
          " \"center\": [0,0,0], \"up\": [0,0,1]}, \"split\": \"bisect\", \"bisect_tol\": 0.01,"
          " \"reuse\": false, \"min_transmittance\": 0.002, \"format\": \"jpeg\", \"quality\": 50,"
          " \"response\": \"json\", \"mode\": \"composite\", \"algorithm\": \"fixed\","
          " \"materials\": [{\"range\": [-1e3, 2.5], \"color\": [0, 0.5, 1], \"opacity\": 0.5}]}");
    puts2("request", "tf.json",
          "{\"volume\": \"phantom:ml\", \"width\": 16, \"height\": 16, \"mode\": \"isosurface\","
          " \"iso\": 0.5, \"transfer_function\": {\"color\": [[0, 1, 1, 1], [0.5, 1, 0, 0],"
          " [0.5, 0, 1, 0]], \"opacity\": [[0, 0], [1, 0.9]], \"unit_distance\": 2},"
          " \"gradient_opacity\": [[0, 0], [4, 1]], \"shading\": {\"ambient\": 0.2,"
          " \"specular_power\": 8}, \"clip_planes\": [{\"point\": [0, 0, 0], \"normal\":"
          " [1, 0, 0]}], \"crop\": [0, 1, 0, 1, 0, 1]}");

    /* ---- DICOM: one 8x8 slice per transfer syntax (fuzz_dicom adds a second slice) ---- */
    {
        const dw_syntax sx[] = {DW_EXPLICIT_LE, DW_IMPLICIT_LE, DW_EXPLICIT_BE, DW_RLE,
                                DW_JPEG_LOSSLESS};
        for (int i = 0; i < 5; i++) {
            int32_t px[64];
            dw_slice s = dw_fuzz_slice(sx[i], 1, px);
            uint8_t *b = NULL;
            size_t n = 0;
            char err[256], name[32];
            if (dw_slice_bytes(&s, &b, &n, err) != 0) {
                fprintf(stderr, "seedgen: dicom seed %d: %s\n", i, err);
                return 1;
            }
            snprintf(name, sizeof name, "slice%d.dcm", i);
            put("dicom", name, b, n, NULL, 0);
            free(b);
        }
        /* MONOCHROME1, another SeriesNumber and description, a slightly jittered position. */
        int32_t px[64];
        dw_slice s = dw_fuzz_slice(DW_EXPLICIT_LE, 1, px);
        s.photometric = "MONOCHROME1", s.series_number = 7, s.has_series_number = 1;
        s.series_description = "AX T1", s.position[2] = 1.003, s.position[1] = 0.1;
        uint8_t *b = NULL;
        size_t n = 0;
        char err[256];
        if (dw_slice_bytes(&s, &b, &n, err) != 0) {
            fprintf(stderr, "seedgen: dicom seed: %s\n", err);
            return 1;
        }
        put("dicom", "mono1.dcm", b, n, NULL, 0);
        free(b);
        /* An enhanced multi-frame file: frames at z = 1, 2, 3 of the fuzz slice's series (so
         * with the target's slice at z = 0 it is a 4-slice volume), given in shuffled order. */
        /* A vol by hand (seedgen links none of cohray's code; the writer reads it inline). */
        static int16_t mf[192];
        static vol mv;
        vol *v = &mv;
        v->nx = v->ny = 8, v->nz = 3, v->sx = v->sy = 0.5, v->sz = 1, v->type = VOL_I16;
        v->data = mf, v->bytes = sizeof mf;
        for (int i = 0; i < 192; i++) mf[i] = (int16_t)((i * 37) % 3000 - 1024);
        static const int order[3] = {2, 0, 1};
        dw_mf_opts o;
        memset(&o, 0, sizeof o);
        o.origin[2] = 1, o.slope = 1, o.intercept = -1024, o.frame_of = order;
        o.series_uid = "1.2.826.0.1.3680043.2.1125.7.9";
        if (dw_multiframe_bytes(v, &o, &b, &n, err) != 0) {
            fprintf(stderr, "seedgen: multi-frame seed: %s\n", err);
            return 1;
        }
        put("dicom", "multiframe.dcm", b, n, NULL, 0);
        free(b);
        o.orient_per_frame = 1, o.syntax = DW_EXPLICIT_BE;
        if (dw_multiframe_bytes(v, &o, &b, &n, err) != 0) return 1;
        put("dicom", "multiframe_be.dcm", b, n, NULL, 0);
        free(b);
    }

    /* ---- image stacks ---- */
    seed_png("g8.png", 4, 3, 8);
    seed_png("g16.png", 4, 3, 16);
    seed_tiff("u8x2.tif", 4, 3, 8, 1, 2);
    seed_tiff("u16.tif", 4, 3, 16, 1, 1);
    seed_tiff("i16x2.tif", 3, 2, 16, 2, 2);

    /* ---- config ---- */
    puts2("config", "full.json",
          "{\n  \"listen\": \"127.0.0.1:8080\",\n  \"threads\": 0,\n  \"cache_mib\": 1024,\n"
          "  \"data_dir\": \"data\",\n  \"web_dir\": \"web\",\n  \"tile_rows\": 8,\n"
          "  \"max_body_bytes\": 1048576,\n  \"max_queue\": 64,\n  \"shutdown_timeout_s\": 10,\n"
          "  \"max_phantom_n\": 512\n}\n");
    puts2("config", "v6.json",
          "{\"listen\": \"[::1]:0\", \"threads\": 4, \"shutdown_timeout_s\": 0.5}");
    puts2("config", "empty.json", "{}");
    puts2("config", "volumes.json",
          "{\"volumes\": [{\"id\": \"mr\", \"path\": \"study\", \"series\": 3, \"resample\": true},"
          " {\"id\": \"mr2\", \"path\": \"study\", \"series\": \"1.2.3.4\"},"
          " {\"id\": \"r\", \"path\": \"a.raw\", \"format\": \"raw\", \"dims\": [2, 2, 2],"
          " \"type\": \"u8\", \"spacing\": [1, 1, 2]}]}");
    return 0;
}
