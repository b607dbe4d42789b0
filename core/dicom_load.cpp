/* dicom_load.cpp - DICOM series into volumes through dcmtk (format and decisions: dicom_load.h).
 * The only file that includes dcmtk, behind the C header core/dicom_load.h.
 *
 * Three steps. (1) The directory is scanned: each candidate entry is checked (no link out of
 * the directory, a regular file, the Part-10 magic) and the DICOM files are sorted by name so
 * that what we report does not depend on readdir order. (2) Each file is parsed by dcmtk; its
 * pixel format is checked before compressed pixel data is decoded (the format sizes the
 * decoder's buffer) and again after; the stored values (bits extracted, sign extended) are kept
 * per slice with their range, and the dcmtk objects dropped. (3) With all slices known the
 * series is checked (one series, one size, one orientation), sorted, spaced, given a type, and
 * the rescaled values go into the volume. Peak memory: the stored samples of every slice plus
 * the volume.
 *
 * dcmtk notes (3.6.7):
 * - Files are read with DcmFileFormat::loadFile, not from a memory buffer: a value longer than
 *   maxReadLength (4 KiB) is then skipped and checked against the bytes left in the file,
 *   loaded only when used. From a DcmInputBufferStream (no stream factory) dcmtk allocates
 *   whatever a length field claims before it finds the data missing - 2.4 GB for a 700-byte
 *   file under the fuzzer.
 * - A value cut short makes loadFile fail (EC_StreamNotifyClient or EC_InvalidStream), never
 *   return a short value; a PixelData value shorter than the image is still checked here.
 * - DcmPolymorphOBOW::getUint8Array returns the value in little-endian byte order and
 *   getUint16Array in host order, whatever the file's VR (OB/OW) and byte order, so 8-bit
 *   pixels are read as bytes and 16-bit ones as words.
 * - dcmtk opens a file again by name to load a deferred value (PixelData): a file replaced in
 *   between is read as it then is, so, as for the other loaders, the directory's checks are no
 *   sandbox against whoever can write it while it loads.
 * No exception crosses the C boundary: the entry points catch everything and report it. */
#include "dicom_load.h"
#include "sample_io.h"

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdarg>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <new>
#include <string>
#include <vector>

#include <dirent.h>
#include <fcntl.h>
#include <limits.h>
#include <pthread.h>
#include <sys/stat.h>
#include <unistd.h>

#include <dcmtk/config/osconfig.h>
#include <dcmtk/dcmdata/dcdatset.h>
#include <dcmtk/dcmdata/dcdeftag.h>
#include <dcmtk/dcmdata/dcdict.h>
#include <dcmtk/dcmdata/dcfilefo.h>
#include <dcmtk/dcmdata/dcistrmb.h>
#include <dcmtk/dcmdata/dcmetinf.h>
#include <dcmtk/dcmdata/dcpixel.h>
#include <dcmtk/dcmdata/dcpixseq.h>
#include <dcmtk/dcmdata/dcpxitem.h>
#include <dcmtk/dcmdata/dcrledrg.h>
#include <dcmtk/dcmdata/dcxfer.h>
#include <dcmtk/dcmjpeg/djdecode.h>
#include <dcmtk/dcmjpls/djdecode.h>
#include <dcmtk/oflog/oflog.h>

static_assert(sizeof(vol_progress) == 16 && alignof(vol_progress) == 8,
              "vol_progress must have core/progress.h's C layout");

namespace {

/* Largest file read: a 16384 x 16384 16-bit slice is 512 MiB; compressed data is smaller, and
 * anything beyond this is not a slice we could hold. */
constexpr long long FILE_MAX = 1LL << 30;
constexpr size_t MAGIC_LEN = 132; /* preamble + "DICM" */

/* ---- dcmtk's globals, set once ---- */

pthread_once_t init_once = PTHREAD_ONCE_INIT;
bool dict_loaded;

void init_dcmtk() {
    OFLog::configure(OFLogger::FATAL_LOG_LEVEL);
    DJDecoderRegistration::registerCodecs();
    DJLSDecoderRegistration::registerCodecs();
    DcmRLEDecoderRegistration::registerCodecs();
    dict_loaded = dcmDataDict.isDictionaryLoaded();
}

/* ---- the directory ---- */

struct entry {
    std::string name, path;
    long long size;
};

/* Opens path for reading if it is a regular file (O_NONBLOCK: a FIFO cannot block the open). */
int open_regular(const char *path, long long *size) {
    int fd = open(path, O_RDONLY | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) return -1;
    struct stat st;
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
        close(fd);
        errno = 0;
        return -1;
    }
    *size = (long long)st.st_size;
    return fd;
}

bool has_magic(const uint8_t *b, size_t len) {
    return len >= MAGIC_LEN && memcmp(b + 128, "DICM", 4) == 0;
}

/* 1: a DICOM file (its size in *size), 0: not one (or unreadable: a scan skips it). */
int probe_file(const char *path, long long *size) {
    int fd = open_regular(path, size);
    if (fd < 0) return 0;
    uint8_t b[MAGIC_LEN];
    size_t got = 0;
    while (got < MAGIC_LEN) {
        ssize_t r = read(fd, b + got, MAGIC_LEN - got);
        if (r < 0 && errno == EINTR) continue;
        if (r <= 0) break;
        got += (size_t)r;
    }
    close(fd);
    return has_magic(b, got) ? 1 : 0;
}

/* Classifies one directory entry: 1 DICOM file (size set), 0 skipped, -1 error (err set): a
 * link that leads out of rdir, when `strict`; otherwise such a link is skipped. Either way
 * nothing outside rdir is read. */
int classify(const char *rdir, const char *path, bool strict, long long *size, char err[256]) {
    struct stat st;
    if (lstat(path, &st) != 0) return 0; /* vanished since readdir */
    if (S_ISDIR(st.st_mode)) return 0;
    if (S_ISLNK(st.st_mode)) {
        char real[PATH_MAX];
        if (!realpath(path, real)) return 0; /* dangling: holds nothing */
        if (!sio_under(rdir, real)) {
            if (!strict) return 0;
            sio_fail(err, path,
                     "symbolic link leads outside the directory (to %.100s): refused; copy the "
                     "file into the directory instead",
                     real);
            return -1;
        }
        if (stat(real, &st) != 0 || !S_ISREG(st.st_mode)) return 0;
    } else if (!S_ISREG(st.st_mode)) {
        return 0;
    }
    return probe_file(path, size);
}

/* Runs f(name, path) for each non-hidden entry of dir; f returns 0 to go on, else stops the
 * scan with that value. Returns -2 when dir cannot be opened. */
template <class F> int each_entry(const char *dir, F f) {
    DIR *d = opendir(dir);
    if (!d) return -2;
    int rc = 0;
    std::string base(dir);
    if (base.empty() || base.back() != '/') base += '/';
    while (struct dirent *e = readdir(d)) {
        if (e->d_name[0] == '.') continue; /* hidden, ".", ".." */
        rc = f(e->d_name, base + e->d_name);
        if (rc != 0) break;
    }
    closedir(d);
    return rc;
}

/* ---- one slice ---- */

/* Stored samples of one file after bit extraction, in the narrowest exact type. */
enum stored_kind { S_U8, S_I8, S_U16, S_I16 };

struct slice {
    const entry *file;
    std::string series;
    bool has_series = false;
    int rows = 0, cols = 0;
    stored_kind kind = S_U8;
    double slope = 1, intercept = 0;
    bool has_pos = false, has_orient = false, has_inst = false, has_spacing = false;
    double pos[3] = {0, 0, 0}, orient[6] = {0, 0, 0, 0, 0, 0}, spacing[2] = {1, 1};
    long inst = 0;
    double thickness = 0, between = 0; /* 0: absent */
    std::vector<uint8_t> data;         /* rows*cols stored values of `kind`, host order */
    double smin = 0, smax = 0;         /* stored range */
    double key = 0;                    /* sort key: position along the normal, or instance */
};

const char *tag_name(const DcmTagKey &t) {
    static const struct {
        DcmTagKey key;
        const char *name;
    } names[] = {
        {DCM_Rows, "Rows (0028,0010)"},
        {DCM_Columns, "Columns (0028,0011)"},
        {DCM_SamplesPerPixel, "SamplesPerPixel (0028,0002)"},
        {DCM_BitsAllocated, "BitsAllocated (0028,0100)"},
        {DCM_BitsStored, "BitsStored (0028,0101)"},
        {DCM_HighBit, "HighBit (0028,0102)"},
        {DCM_PixelRepresentation, "PixelRepresentation (0028,0103)"},
        {DCM_RescaleSlope, "RescaleSlope (0028,1053)"},
        {DCM_RescaleIntercept, "RescaleIntercept (0028,1052)"},
        {DCM_ImagePositionPatient, "ImagePositionPatient (0020,0032)"},
        {DCM_ImageOrientationPatient, "ImageOrientationPatient (0020,0037)"},
        {DCM_PixelSpacing, "PixelSpacing (0028,0030)"},
        {DCM_SliceThickness, "SliceThickness (0018,0050)"},
        {DCM_SpacingBetweenSlices, "SpacingBetweenSlices (0018,0088)"},
        {DCM_InstanceNumber, "InstanceNumber (0020,0013)"},
        {DCM_NumberOfFrames, "NumberOfFrames (0028,0008)"},
        {DCM_SeriesInstanceUID, "SeriesInstanceUID (0020,000E)"},
    };
    for (const auto &n : names)
        if (n.key == t) return n.name;
    return "an attribute";
}

/* An unsigned short attribute: 1 found (in *out), 0 absent, -1 present but unreadable. */
int get_us(DcmDataset *ds, const DcmTagKey &t, const char *path, unsigned *out, char err[256]) {
    DcmElement *e = nullptr;
    if (ds->findAndGetElement(t, e).bad() || !e || e->getLength() == 0) return 0;
    Uint16 v = 0;
    OFCondition c = e->getUint16(v);
    if (c.bad()) {
        sio_fail(err, path, "%s cannot be read as a number: %s", tag_name(t), c.text());
        return -1;
    }
    *out = v;
    return 1;
}

/* A required unsigned short: 0, or -1 with err. */
int need_us(DcmDataset *ds, const DcmTagKey &t, const char *path, unsigned *out, char err[256]) {
    int r = get_us(ds, t, path, out, err);
    if (r == 0) sio_fail(err, path, "no %s: not an image slice", tag_name(t));
    return r > 0 ? 0 : -1;
}

/* A decimal string (DS) attribute of exactly n finite values: 1 found, 0 absent, -1 bad. */
int get_ds(DcmDataset *ds, const DcmTagKey &t, unsigned n, const char *path, double *out,
           char err[256]) {
    DcmElement *e = nullptr;
    if (ds->findAndGetElement(t, e).bad() || !e || e->getLength() == 0) return 0;
    if (e->getVM() != n) {
        sio_fail(err, path, "%s has %lu values, need %u", tag_name(t), e->getVM(), n);
        return -1;
    }
    for (unsigned i = 0; i < n; i++) {
        Float64 v = 0;
        OFCondition c = e->getFloat64(v, i);
        if (c.bad() || !std::isfinite(v)) {
            OFString s;
            e->getOFString(s, i);
            sio_fail(err, path, "%s value %u (\"%.40s\") is not a finite number", tag_name(t),
                     i + 1, s.c_str());
            return -1;
        }
        out[i] = v;
    }
    return 1;
}

/* An integer string (IS) attribute: 1 found, 0 absent, -1 bad. */
int get_is(DcmDataset *ds, const DcmTagKey &t, const char *path, long *out, char err[256]) {
    DcmElement *e = nullptr;
    if (ds->findAndGetElement(t, e).bad() || !e || e->getLength() == 0) return 0;
    Sint32 v = 0;
    OFCondition c = e->getSint32(v);
    if (c.bad()) {
        OFString s;
        e->getOFString(s, 0);
        sio_fail(err, path, "%s (\"%.40s\") is not an integer", tag_name(t), s.c_str());
        return -1;
    }
    *out = v;
    return 1;
}

/* The file is still the regular file of the size the scan found, and not too big. */
int check_file(const entry &f, char err[256]) {
    long long size = 0;
    int fd = open_regular(f.path.c_str(), &size);
    if (fd < 0) {
        sio_fail(err, f.path.c_str(), "cannot open: %s",
                 errno ? strerror(errno) : "no longer a regular file");
        return -1;
    }
    close(fd);
    if (size != f.size) {
        sio_fail(err, f.path.c_str(), "changed size while the directory was read (%lld, now %lld)",
                 f.size, size);
        return -1;
    }
    if (size > FILE_MAX) {
        sio_fail(err, f.path.c_str(), "%lld bytes: larger than the %lld a slice file may have",
                 size, FILE_MAX);
        return -1;
    }
    return 0;
}

struct pixel_format {
    unsigned rows = 0, cols = 0, spp = 1, alloc = 0, stored = 0, high = 0, rep = 0;
};

/* Reads and checks the pixel format attributes (defaults: dicom_load.h). */
int read_format(DcmDataset *ds, const char *path, pixel_format &pf, char err[256]) {
    pf = pixel_format();
    if (need_us(ds, DCM_Rows, path, &pf.rows, err) != 0 ||
        need_us(ds, DCM_Columns, path, &pf.cols, err) != 0 ||
        need_us(ds, DCM_BitsAllocated, path, &pf.alloc, err) != 0)
        return -1;
    if (get_us(ds, DCM_SamplesPerPixel, path, &pf.spp, err) < 0) return -1;
    int r = get_us(ds, DCM_BitsStored, path, &pf.stored, err);
    if (r < 0) return -1;
    if (r == 0) pf.stored = pf.alloc;
    r = get_us(ds, DCM_HighBit, path, &pf.high, err);
    if (r < 0) return -1;
    if (r == 0) pf.high = pf.stored ? pf.stored - 1 : 0;
    if (get_us(ds, DCM_PixelRepresentation, path, &pf.rep, err) < 0) return -1;

    if (pf.spp != 1) {
        sio_fail(err, path, "SamplesPerPixel is %u: only single-channel (grey) images load",
                 pf.spp);
        return -1;
    }
    if (pf.rows < 2 || pf.rows > VOL_MAX_DIM || pf.cols < 2 || pf.cols > VOL_MAX_DIM) {
        sio_fail(err, path, "image is %u x %u (Columns x Rows): each must be 2..%d", pf.cols,
                 pf.rows, VOL_MAX_DIM);
        return -1;
    }
    if (pf.alloc != 8 && pf.alloc != 16) {
        sio_fail(err, path, "BitsAllocated is %u: only 8 and 16 are supported", pf.alloc);
        return -1;
    }
    if (pf.stored < 1 || pf.stored > pf.alloc) {
        sio_fail(err, path, "BitsStored is %u, must be 1..BitsAllocated (%u)", pf.stored, pf.alloc);
        return -1;
    }
    if (pf.high + 1 < pf.stored || pf.high >= pf.alloc) {
        sio_fail(err, path, "HighBit is %u, must be %u..%u (BitsStored %u, BitsAllocated %u)",
                 pf.high, pf.stored - 1, pf.alloc - 1, pf.stored, pf.alloc);
        return -1;
    }
    if (pf.rep > 1) {
        sio_fail(err, path, "PixelRepresentation is %u, must be 0 (unsigned) or 1 (signed)",
                 pf.rep);
        return -1;
    }
    return 0;
}

/* dcmtk 3.6.7's JPEG decoder (dcmjpeg, the syntaxes JPEG Process 1 to 14 SV1) first walks the
 * frame's first fragment marker by marker to find the frame header's precision
 * (DJCodecDecoder::scanJpegDataForBitDepth), and its walk does not move past a TEM marker
 * (FF 01): such a stream hangs the loader forever (found by fuzz_dicom). The same walk is made
 * here first, bounded, and a stream on which it would stall is refused. Returns 0 when the walk
 * ends (a frame header, or dcmtk's own refusal), -1 with err when it would not. */
int jpeg_walk_ends(DcmDataset *ds, E_TransferSyntax xfer, const char *path, char err[256]) {
    DcmElement *el = nullptr;
    if (ds->findAndGetElement(DCM_PixelData, el).bad() || !el) return 0; /* reported later */
    DcmPixelSequence *seq = nullptr;
    if (OFstatic_cast(DcmPixelData *, el)
            ->getEncapsulatedRepresentation(xfer, nullptr, seq)
            .bad() ||
        !seq)
        return 0;
    DcmPixelItem *item = nullptr;
    Uint8 *p = nullptr;
    if (seq->card() < 2 || seq->getItem(item, 1).bad() || !item || item->getUint8Array(p).bad() ||
        !p)
        return 0; /* dcmtk refuses these itself */
    const unsigned long n = item->getLength();
    unsigned long off = 0;
    while (off + 4 < n) {
        unsigned m = (unsigned)p[off] << 8 | p[off + 1];
        unsigned len = (unsigned)p[off + 2] << 8 | p[off + 3];
        if (m == 0xff01) {
            sio_fail(err, path,
                     "corrupt JPEG data: a TEM marker at byte %lu of the first "
                     "fragment, before the frame header",
                     off);
            return -1;
        }
        if ((m >= 0xffc0 && m <= 0xffcf && m != 0xffc4 && m != 0xffc8 && m != 0xffcc))
            return 0; /* the frame header: dcmtk stops here */
        if (m == 0xffff)
            off += 1;
        else if (m >= 0xffd0 && m <= 0xffd9)
            off += 2;
        else if (m == 0xffc4 || m == 0xffc8 || m == 0xffcc || (m >= 0xffda && m <= 0xfffe))
            off += len + 2;
        else if (p[off] == 0xff && p[off + 1] > 2 && p[off + 1] <= 0xbf)
            off += 2;
        else
            return 0; /* not a marker: dcmtk gives up, and says so */
    }
    return 0;
}

const char *xfer_label(E_TransferSyntax x, DcmFileFormat &ff, std::string &store) {
    OFString uid;
    if (ff.getMetaInfo() && ff.getMetaInfo()->findAndGetOFString(DCM_TransferSyntaxUID, uid).good())
        store = uid.c_str();
    DcmXfer dx(x);
    if (x != EXS_Unknown)
        store = std::string(dx.getXferName()) + " (" + dx.getXferID() + ")";
    else if (store.empty())
        store = "unknown";
    else
        store = "\"" + store.substr(0, 64) + "\"";
    return store.c_str();
}

/* Stored value of sample word w: bits [high-bits+1, high], sign-extended when signed. */
inline int32_t extract(uint32_t w, int shift, uint32_t mask, uint32_t sign) {
    uint32_t u = (w >> shift) & mask;
    return sign ? (int32_t)((u ^ sign) - sign) : (int32_t)u;
}

/* Parses one file into s (everything but the sort key). */
int read_slice(const entry &f, slice &s, vol_progress *prog, char err[256]) {
    const char *path = f.path.c_str();
    if (check_file(f, err) != 0) return -1;
    DcmFileFormat ff;
    {
        OFCondition c = ff.loadFile(OFFilename(path), EXS_Unknown, EGL_noChange, DCM_MaxReadLength,
                                    ERM_fileOnly);
        if (c == EC_StreamNotifyClient) {
            sio_fail(err, path, "truncated: the file ends inside an element");
            return -1;
        }
        if (c.bad()) { /* a value cut short is "Invalid stream" or "premature end" */
            sio_fail(err, path, "truncated or corrupt DICOM data (dcmtk: %s)", c.text());
            return -1;
        }
    }
    DcmDataset *ds = ff.getDataset();
    if (!ds) {
        sio_fail(err, path, "no dataset after the file meta information");
        return -1;
    }
    E_TransferSyntax xfer = ds->getOriginalXfer();
    std::string xname;
    if (xfer == EXS_Unknown) {
        sio_fail(err, path, "unknown transfer syntax %s", xfer_label(xfer, ff, xname));
        return -1;
    }

    long frames = 1;
    if (get_is(ds, DCM_NumberOfFrames, path, &frames, err) < 0) return -1;
    if (frames != 1) {
        sio_fail(err, path, "NumberOfFrames is %ld: only single-frame slices are supported",
                 frames);
        return -1;
    }
    OFString uid;
    s.has_series = ds->findAndGetOFString(DCM_SeriesInstanceUID, uid).good() && !uid.empty();
    s.series = s.has_series ? uid.c_str() : "";

    /* The pixel format is checked before decoding, as it sizes the decoder's buffer, and
     * read again after (a decoder may rewrite it). */
    pixel_format pf;
    if (read_format(ds, path, pf, err) != 0) return -1;
    DcmXfer dx(xfer);
    if (dx.isEncapsulated()) {
        if (xfer >= EXS_JPEGProcess1 && xfer <= EXS_JPEGProcess14SV1 &&
            jpeg_walk_ends(ds, xfer, path, err) != 0)
            return -1;
        OFCondition c = ds->chooseRepresentation(EXS_LittleEndianExplicit, nullptr);
        if (c.bad() || !ds->canWriteXfer(EXS_LittleEndianExplicit)) {
            sio_fail(err, path,
                     "cannot decode pixel data in %s: %s (supported: uncompressed, RLE, JPEG, "
                     "JPEG-LS)",
                     xfer_label(xfer, ff, xname), c.bad() ? c.text() : "no decoder");
            return -1;
        }
        if (read_format(ds, path, pf, err) != 0) return -1;
    }
    unsigned rows = pf.rows, cols = pf.cols, alloc = pf.alloc, stored = pf.stored;
    unsigned high = pf.high, rep = pf.rep;
    int r;

    double v2[2];
    if ((r = get_ds(ds, DCM_RescaleSlope, 1, path, &s.slope, err)) < 0) return -1;
    if (r == 0) s.slope = 1;
    if (s.slope == 0) {
        sio_fail(err, path, "RescaleSlope is 0: every value would be the intercept");
        return -1;
    }
    if ((r = get_ds(ds, DCM_RescaleIntercept, 1, path, &s.intercept, err)) < 0) return -1;
    if (r == 0) s.intercept = 0;
    if ((r = get_ds(ds, DCM_ImagePositionPatient, 3, path, s.pos, err)) < 0) return -1;
    s.has_pos = r > 0;
    if ((r = get_ds(ds, DCM_ImageOrientationPatient, 6, path, s.orient, err)) < 0) return -1;
    s.has_orient = r > 0;
    if ((r = get_ds(ds, DCM_PixelSpacing, 2, path, v2, err)) < 0) return -1;
    s.has_spacing = r > 0;
    if (s.has_spacing) {
        if (!(v2[0] > 0 && v2[1] > 0)) {
            sio_fail(err, path, "PixelSpacing is %g\\%g: both must be > 0", v2[0], v2[1]);
            return -1;
        }
        s.spacing[0] = v2[0], s.spacing[1] = v2[1];
    }
    if ((r = get_is(ds, DCM_InstanceNumber, path, &s.inst, err)) < 0) return -1;
    s.has_inst = r > 0;
    /* Only the fallback spacing uses these: a bad one is ignored, not fatal. */
    char ignore[256];
    if (get_ds(ds, DCM_SliceThickness, 1, path, v2, ignore) > 0 && v2[0] > 0) s.thickness = v2[0];
    if (get_ds(ds, DCM_SpacingBetweenSlices, 1, path, v2, ignore) > 0 && v2[0] > 0)
        s.between = v2[0];

    /* The pixels. */
    DcmElement *pe = nullptr;
    if (ds->findAndGetElement(DCM_PixelData, pe).bad() || !pe) {
        sio_fail(err, path, "no PixelData (7FE0,0010)");
        return -1;
    }
    size_t count = (size_t)rows * cols, bytes = alloc / 8;
    size_t need = count * bytes;
    const uint8_t *p8 = nullptr;
    const uint16_t *p16 = nullptr;
    OFCondition c;
    if (bytes == 1) {
        Uint8 *p = nullptr;
        c = pe->getUint8Array(p);
        p8 = p;
    } else {
        Uint16 *p = nullptr;
        c = pe->getUint16Array(p);
        p16 = p;
    }
    size_t have = pe->getLength();
    if (c.bad() || (!p8 && !p16)) {
        sio_fail(err, path, "cannot read PixelData in %s: %s", xfer_label(xfer, ff, xname),
                 c.bad() ? c.text() : "no uncompressed pixel value");
        return -1;
    }
    if (have < need) {
        sio_fail(err, path, "PixelData holds %zu bytes, %u x %u samples of %u bits need %zu", have,
                 cols, rows, alloc, need);
        return -1;
    }

    s.rows = (int)rows, s.cols = (int)cols;
    bool sgn = rep == 1;
    s.kind = bytes == 1 ? (sgn ? S_I8 : S_U8) : (sgn ? S_I16 : S_U16);
    int shift = (int)(high + 1 - stored);
    uint32_t mask = stored >= 32 ? 0xffffffffu : ((1u << stored) - 1);
    uint32_t sign = sgn ? (1u << (stored - 1)) : 0;
    s.data.resize(need);
    int32_t lo = INT32_MAX, hi = INT32_MIN;
    for (size_t i = 0; i < count; i++) {
        int32_t v = extract(bytes == 1 ? p8[i] : p16[i], shift, mask, sign);
        lo = std::min(lo, v), hi = std::max(hi, v);
        switch (s.kind) {
        case S_U8:
            s.data[i] = (uint8_t)v;
            break;
        case S_I8:
            s.data[i] = (uint8_t)(int8_t)v;
            break;
        case S_U16: {
            uint16_t w = (uint16_t)v;
            memcpy(&s.data[2 * i], &w, 2);
            break;
        }
        case S_I16: {
            int16_t w = (int16_t)v;
            memcpy(&s.data[2 * i], &w, 2);
            break;
        }
        }
    }
    s.smin = lo, s.smax = hi;
    vol_progress_add(prog, (uint64_t)f.size);
    return 0;
}

inline double stored_at(const slice &s, size_t i) {
    switch (s.kind) {
    case S_U8:
        return s.data[i];
    case S_I8:
        return (int8_t)s.data[i];
    case S_U16: {
        uint16_t w;
        memcpy(&w, &s.data[2 * i], 2);
        return w;
    }
    default: {
        int16_t w;
        memcpy(&w, &s.data[2 * i], 2);
        return w;
    }
    }
}

/* ---- the series ---- */

int check_series(const char *dir, const std::vector<slice> &sl, char err[256]) {
    std::vector<const slice *> firsts; /* first slice of each distinct series */
    for (const slice &s : sl) {
        bool known = false;
        for (const slice *f : firsts)
            if (f->has_series == s.has_series && f->series == s.series) known = true;
        if (!known) firsts.push_back(&s);
    }
    if (firsts.size() == 1) return 0;
    std::string list;
    for (size_t i = 0; i < firsts.size() && i < 3; i++) {
        const slice *f = firsts[i];
        const char *slash = strrchr(f->file->path.c_str(), '/');
        list += (i ? ", " : "") + std::string(slash ? slash + 1 : f->file->path.c_str()) + " " +
                (f->has_series ? f->series.substr(0, 40) : std::string("(no SeriesInstanceUID)"));
    }
    sio_fail(err, dir,
             "holds %zu series (different SeriesInstanceUID: %s%s): put each series in a "
             "directory of its own",
             firsts.size(), list.c_str(), firsts.size() > 3 ? ", ..." : "");
    return -1;
}

const char *base_name(const slice &s) {
    const char *p = s.file->path.c_str(), *slash = strrchr(p, '/');
    return slash ? slash + 1 : p;
}

/* Sorts sl and sets the spacing. */
int order_slices(const char *dir, std::vector<slice> &sl, double sp[3], char err[256]) {
    const slice &s0 = sl[0];
    for (const slice &s : sl) {
        if (s.has_spacing != s0.has_spacing ||
            std::fabs(s.spacing[0] - s0.spacing[0]) > 1e-4 * s0.spacing[0] ||
            std::fabs(s.spacing[1] - s0.spacing[1]) > 1e-4 * s0.spacing[1]) {
            sio_fail(
                err, s.file->path.c_str(),
                "PixelSpacing %s differs from %s's %s: all slices need the same",
                s.has_spacing
                    ? (std::to_string(s.spacing[0]) + "\\" + std::to_string(s.spacing[1])).c_str()
                    : "(absent)",
                base_name(s0),
                s0.has_spacing
                    ? (std::to_string(s0.spacing[0]) + "\\" + std::to_string(s0.spacing[1])).c_str()
                    : "(absent)");
            return -1;
        }
    }
    sp[0] = s0.spacing[1]; /* between columns */
    sp[1] = s0.spacing[0]; /* between rows */

    bool geom = true;
    for (const slice &s : sl) geom = geom && s.has_pos && s.has_orient;
    double n[3] = {0, 0, 0};
    if (geom) {
        const double *o = s0.orient;
        for (const slice &s : sl)
            for (int i = 0; i < 6; i++)
                if (std::fabs(s.orient[i] - o[i]) > 1e-4) {
                    sio_fail(err, s.file->path.c_str(),
                             "ImageOrientationPatient %g\\%g\\%g\\%g\\%g\\%g differs from %s's "
                             "%g\\%g\\%g\\%g\\%g\\%g: all slices need one orientation",
                             s.orient[0], s.orient[1], s.orient[2], s.orient[3], s.orient[4],
                             s.orient[5], base_name(s0), o[0], o[1], o[2], o[3], o[4], o[5]);
                    return -1;
                }
        n[0] = o[1] * o[5] - o[2] * o[4];
        n[1] = o[2] * o[3] - o[0] * o[5];
        n[2] = o[0] * o[4] - o[1] * o[3];
        double len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        double lr = std::sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2]);
        double lc = std::sqrt(o[3] * o[3] + o[4] * o[4] + o[5] * o[5]);
        if (std::fabs(lr - 1) > 0.01 || std::fabs(lc - 1) > 0.01 || std::fabs(len - 1) > 0.01) {
            sio_fail(err, s0.file->path.c_str(),
                     "ImageOrientationPatient %g\\%g\\%g\\%g\\%g\\%g is not two orthogonal unit "
                     "vectors",
                     o[0], o[1], o[2], o[3], o[4], o[5]);
            return -1;
        }
        for (double &c : n) c /= len;
        for (slice &s : sl) s.key = s.pos[0] * n[0] + s.pos[1] * n[1] + s.pos[2] * n[2];
    } else {
        for (const slice &s : sl)
            if (!s.has_inst) {
                sio_fail(err, s.file->path.c_str(),
                         "no InstanceNumber, and not every slice has ImagePositionPatient and "
                         "ImageOrientationPatient: cannot order the slices");
                return -1;
            }
        for (slice &s : sl) s.key = (double)s.inst;
    }
    std::stable_sort(sl.begin(), sl.end(),
                     [](const slice &a, const slice &b) { return a.key < b.key; });

    size_t m = sl.size();
    for (size_t k = 0; k + 1 < m; k++) {
        double gap = sl[k + 1].key - sl[k].key;
        if (geom ? gap <= 1e-4 : gap == 0) {
            sio_fail(err, dir, "%s and %s have the same %s (%g): duplicate slices",
                     base_name(sl[k]), base_name(sl[k + 1]),
                     geom ? "position along the slice normal" : "InstanceNumber", sl[k].key);
            return -1;
        }
    }
    if (!geom) {
        sp[2] = s0.between > 0 ? s0.between : s0.thickness > 0 ? s0.thickness : 1;
        return 0;
    }
    /* Gaps are held to the (lower) median, so that the one reported is the odd one out. */
    std::vector<double> gaps(m - 1);
    for (size_t k = 0; k + 1 < m; k++) gaps[k] = sl[k + 1].key - sl[k].key;
    std::vector<double> sorted(gaps);
    std::sort(sorted.begin(), sorted.end());
    double median = sorted[(m - 2) / 2];
    size_t worst = 0;
    for (size_t k = 0; k + 1 < m; k++)
        if (std::fabs(gaps[k] - median) > std::fabs(gaps[worst] - median)) worst = k;
    if (std::fabs(gaps[worst] - median) > 0.01 * median) {
        sio_fail(err, dir,
                 "slices are not evenly spaced: %s to %s is %g apart, the usual gap is %g (a "
                 "missing slice?); only regular grids are supported",
                 base_name(sl[worst]), base_name(sl[worst + 1]), gaps[worst], median);
        return -1;
    }
    double mean = (sl[m - 1].key - sl[0].key) / (double)(m - 1);
    for (size_t k = 1; k < m; k++) {
        double d[3], along = sl[k].key - sl[0].key, side = 0;
        for (int i = 0; i < 3; i++) d[i] = sl[k].pos[i] - sl[0].pos[i] - along * n[i];
        side = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        if (side > 0.01 * along + 1e-3) {
            sio_fail(err, dir,
                     "slice positions drift sideways: %s is %g off the normal through %s, %g "
                     "along it (gantry tilt?); a sheared grid is not supported",
                     base_name(sl[k]), side, base_name(sl[0]), along);
            return -1;
        }
    }
    sp[2] = mean;
    return 0;
}

bool fits(double lo, double hi, vol_type t) {
    switch (t) {
    case VOL_U8:
        return lo >= 0 && hi <= 255;
    case VOL_U16:
        return lo >= 0 && hi <= 65535;
    case VOL_I16:
        return lo >= -32768 && hi <= 32767;
    default:
        return true;
    }
}

vol_type choose_type(const std::vector<slice> &sl) {
    bool integral = true, all_u8 = true, all_unsigned = true;
    double lo = INFINITY, hi = -INFINITY;
    for (const slice &s : sl) {
        integral = integral && s.slope == 1 && std::floor(s.intercept) == s.intercept &&
                   std::fabs(s.intercept) < 1e9;
        all_u8 = all_u8 && s.kind == S_U8;
        all_unsigned = all_unsigned && (s.kind == S_U8 || s.kind == S_U16);
        double a = s.smin * s.slope + s.intercept, b = s.smax * s.slope + s.intercept;
        lo = std::min(lo, std::min(a, b)), hi = std::max(hi, std::max(a, b));
    }
    if (!integral) return VOL_F32;
    vol_type natural = all_u8 ? VOL_U8 : all_unsigned ? VOL_U16 : VOL_I16;
    const vol_type order[] = {natural, VOL_I16, VOL_U16};
    for (vol_type t : order)
        if (fits(lo, hi, t)) return t;
    return VOL_F32;
}

void fill_slice(const slice &s, vol *v, size_t k) {
    size_t count = (size_t)v->nx * (size_t)v->ny, at = k * count;
    for (size_t i = 0; i < count; i++) {
        double x = stored_at(s, i) * s.slope + s.intercept;
        switch (v->type) {
        case VOL_U8:
            ((uint8_t *)v->data)[at + i] = (uint8_t)x;
            break;
        case VOL_U16:
            ((uint16_t *)v->data)[at + i] = (uint16_t)x;
            break;
        case VOL_I16:
            ((int16_t *)v->data)[at + i] = (int16_t)x;
            break;
        case VOL_F32:
            ((float *)v->data)[at + i] = (float)x;
            break;
        }
    }
}

int scan(const char *dir, std::vector<entry> &files, vol_progress *prog, char err[256]) {
    char rdir[PATH_MAX];
    if (!realpath(dir, rdir)) {
        sio_fail(err, dir, "cannot open directory: %s", strerror(errno));
        return -1;
    }
    bool too_many = false;
    int rc = each_entry(dir, [&](const char *name, const std::string &path) {
        long long size = 0;
        int r = classify(rdir, path.c_str(), true, &size, err);
        if (r < 0) return -1;
        if (r == 0) return 0;
        if (files.size() >= (size_t)VOL_MAX_DIM) {
            too_many = true;
            return -1;
        }
        files.push_back(entry{name, path, size});
        return 0;
    });
    if (rc == -2) {
        sio_fail(err, dir, "cannot open directory: %s", strerror(errno));
        return -1;
    }
    if (too_many) {
        sio_fail(err, dir, "holds more than %d DICOM files: more slices than a volume may have",
                 VOL_MAX_DIM);
        return -1;
    }
    if (rc != 0) return -1;
    if (files.size() < 2) {
        sio_fail(err, dir, "holds %zu DICOM file%s: a volume needs at least 2 slices", files.size(),
                 files.size() == 1 ? "" : "s");
        return -1;
    }
    std::sort(files.begin(), files.end(),
              [](const entry &a, const entry &b) { return a.name < b.name; });
    for (const entry &f : files) vol_progress_expect(prog, (uint64_t)f.size);
    return 0;
}

vol *load(const char *dir, vol_progress *prog, char err[256]) {
    std::vector<entry> files;
    if (scan(dir, files, prog, err) != 0) return nullptr;

    std::vector<slice> sl(files.size());
    for (size_t i = 0; i < files.size(); i++) {
        slice &s = sl[i];
        s.file = &files[i];
        if (read_slice(files[i], s, prog, err) != 0) return nullptr;
        if (i == 0) { /* the whole series' size is known now: refuse it before reading on */
            int n[3] = {s.cols, s.rows, (int)files.size()};
            if (sio_check_count(n, dir, err) != 0) return nullptr;
        }
        if (s.rows != sl[0].rows || s.cols != sl[0].cols) {
            sio_fail(
                err, files[i].path.c_str(),
                "image is %d x %d (Columns x Rows) but %s is %d x %d: all slices need one size",
                s.cols, s.rows, base_name(sl[0]), sl[0].cols, sl[0].rows);
            return nullptr;
        }
    }
    if (check_series(dir, sl, err) != 0) return nullptr;
    double sp[3];
    if (order_slices(dir, sl, sp, err) != 0) return nullptr;

    char verr[256];
    vol *v =
        vol_new(sl[0].cols, sl[0].rows, (int)sl.size(), choose_type(sl), sp[0], sp[1], sp[2], verr);
    if (!v) {
        sio_fail(err, dir, "%s", verr);
        return nullptr;
    }
    for (size_t k = 0; k < sl.size(); k++) {
        fill_slice(sl[k], v, k);
        std::vector<uint8_t>().swap(sl[k].data);
    }
    if (vol_finish(v, verr) != 0) {
        sio_fail(err, dir, "%s", verr);
        vol_free(v);
        return nullptr;
    }
    return v;
}

} // namespace

extern "C" int dicom_dir_probe(const char *dir) {
    if (!dir || !*dir) return 0;
    try {
        char rdir[PATH_MAX];
        if (!realpath(dir, rdir)) return 0;
        char err[256];
        int rc = each_entry(dir, [&](const char *, const std::string &path) {
            long long size;
            return classify(rdir, path.c_str(), false, &size, err) > 0 ? 1 : 0;
        });
        return rc == 1;
    } catch (...) {
        return 0;
    }
}

extern "C" vol *dicom_load(const char *dir, vol_progress *prog, char err[256]) {
    if (!dir || !*dir) {
        snprintf(err, 256, "dicom_load: no directory named");
        return nullptr;
    }
    pthread_once(&init_once, init_dcmtk);
    if (!dict_loaded) {
        sio_fail(err, dir,
                 "dcmtk's data dictionary is not loaded (is dicom.dic installed, DCMDICTPATH "
                 "right?): DICOM files cannot be read");
        return nullptr;
    }
    try {
        return load(dir, prog, err);
    } catch (const std::bad_alloc &) {
        sio_fail(err, dir, "out of memory");
    } catch (const std::exception &e) {
        sio_fail(err, dir, "internal error: %.150s", e.what());
    } catch (...) {
        sio_fail(err, dir, "internal error");
    }
    return nullptr;
}
