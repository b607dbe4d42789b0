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

static_assert(sizeof(vol_progress) == 32 && alignof(vol_progress) == 8,
              "vol_progress must have core/progress.h's C layout");

namespace {

/* Largest file read: a multi-frame file may hold a whole volume (at most VOL_MAX_SAMPLES 16-bit
 * samples, 8 GiB); anything beyond this is not an image we could hold. */
constexpr long long FILE_MAX = 1LL << 33;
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

/* What names a series: its UID, number and description (top-level attributes). */
struct series_id {
    std::string uid;
    bool has_uid = false;
    long number = 0;
    bool has_number = false;
    std::string desc;
};

/* The geometry and rescale of one image (a file's top level, overridden for a frame of a
 * multi-frame file by its functional groups). */
struct geom {
    double slope = 1, intercept = 0;
    bool has_pos = false, has_orient = false, has_inst = false, has_spacing = false;
    double pos[3] = {0, 0, 0}, orient[6] = {0, 0, 0, 0, 0, 0}, spacing[2] = {1, 1};
    long inst = 0;
    double thickness = 0, between = 0; /* 0: absent */
};

/* One slice: a single-frame file, or one frame of a multi-frame file. */
struct slice {
    const entry *file;
    int frame = -1;    /* 0-based frame of a multi-frame file; -1: a single-frame file */
    std::string label; /* the file's name, and " frame N" (1-based) for a frame: for messages */
    series_id series;
    int rows = 0, cols = 0;
    stored_kind kind = S_U8;
    geom g;
    bool mono1 = false;        /* PhotometricInterpretation MONOCHROME1: stored values inverted */
    std::vector<uint8_t> data; /* rows*cols stored values of `kind`, host order */
    double smin = 0, smax = 0; /* stored range */
    double key = 0;            /* sort key: position along the normal, or instance */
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
        {DCM_SeriesNumber, "SeriesNumber (0020,0011)"},
        {DCM_PhotometricInterpretation, "PhotometricInterpretation (0028,0004)"},
    };
    for (const auto &n : names)
        if (n.key == t) return n.name;
    return "an attribute";
}

/* An unsigned short attribute: 1 found (in *out), 0 absent, -1 present but unreadable. */
int get_us(DcmItem *ds, const DcmTagKey &t, const char *path, unsigned *out, char err[256]) {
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
int need_us(DcmItem *ds, const DcmTagKey &t, const char *path, unsigned *out, char err[256]) {
    int r = get_us(ds, t, path, out, err);
    if (r == 0) sio_fail(err, path, "no %s: not an image slice", tag_name(t));
    return r > 0 ? 0 : -1;
}

/* A decimal string (DS) attribute of exactly n finite values: 1 found, 0 absent, -1 bad. */
int get_ds(DcmItem *ds, const DcmTagKey &t, unsigned n, const char *path, double *out,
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
int get_is(DcmItem *ds, const DcmTagKey &t, const char *path, long *out, char err[256]) {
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
int read_format(DcmItem *ds, const char *path, pixel_format &pf, char err[256]) {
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

/* The geometry attributes present in item `it` into g (absent ones leave g as it is). */
int read_geom(DcmItem *it, const char *path, geom &g, char err[256]) {
    int r;
    double v2[2], v1;
    if ((r = get_ds(it, DCM_RescaleSlope, 1, path, &v1, err)) < 0) return -1;
    if (r > 0) {
        if (v1 == 0) {
            sio_fail(err, path, "RescaleSlope is 0: every value would be the intercept");
            return -1;
        }
        g.slope = v1;
    }
    if ((r = get_ds(it, DCM_RescaleIntercept, 1, path, &v1, err)) < 0) return -1;
    if (r > 0) g.intercept = v1;
    if ((r = get_ds(it, DCM_ImagePositionPatient, 3, path, g.pos, err)) < 0) return -1;
    if (r > 0) g.has_pos = true;
    if ((r = get_ds(it, DCM_ImageOrientationPatient, 6, path, g.orient, err)) < 0) return -1;
    if (r > 0) g.has_orient = true;
    if ((r = get_ds(it, DCM_PixelSpacing, 2, path, v2, err)) < 0) return -1;
    if (r > 0) {
        if (!(v2[0] > 0 && v2[1] > 0)) {
            sio_fail(err, path, "PixelSpacing is %g\\%g: both must be > 0", v2[0], v2[1]);
            return -1;
        }
        g.has_spacing = true, g.spacing[0] = v2[0], g.spacing[1] = v2[1];
    }
    if ((r = get_is(it, DCM_InstanceNumber, path, &g.inst, err)) < 0) return -1;
    if (r > 0) g.has_inst = true;
    /* Only the fallback spacing and a warning use these: a bad one is ignored, not fatal. */
    char ignore[256];
    if (get_ds(it, DCM_SliceThickness, 1, path, v2, ignore) > 0 && v2[0] > 0) g.thickness = v2[0];
    if (get_ds(it, DCM_SpacingBetweenSlices, 1, path, v2, ignore) > 0 && v2[0] > 0)
        g.between = v2[0];
    return 0;
}

/* A functional group item (shared, or one frame's): the macros that place and rescale a frame,
 * each a sequence of one item. */
int apply_groups(DcmItem *grp, const char *path, geom &g, char err[256]) {
    if (!grp) return 0;
    static const DcmTagKey seqs[] = {DCM_PlanePositionSequence, DCM_PlaneOrientationSequence,
                                     DCM_PixelMeasuresSequence,
                                     DCM_PixelValueTransformationSequence};
    for (const DcmTagKey &t : seqs) {
        DcmItem *it = nullptr;
        if (grp->findAndGetSequenceItem(t, it, 0).good() && it && read_geom(it, path, g, err) != 0)
            return -1;
    }
    return 0;
}

/* A string attribute, trimmed; "" when absent. */
std::string get_text(DcmItem *it, const DcmTagKey &t) {
    OFString v;
    if (it->findAndGetOFString(t, v).bad()) return "";
    std::string s = v.c_str();
    size_t a = s.find_first_not_of(" \t"), b = s.find_last_not_of(" \t");
    return a == std::string::npos ? "" : s.substr(a, b - a + 1);
}

void read_series_id(DcmItem *ds, series_id &id) {
    id.uid = get_text(ds, DCM_SeriesInstanceUID);
    id.has_uid = !id.uid.empty();
    char ignore[256];
    id.has_number = get_is(ds, DCM_SeriesNumber, "", &id.number, ignore) > 0;
    id.desc = get_text(ds, DCM_SeriesDescription);
}

/* Which series a load wants (dicom_load.h "series"). */
struct series_filter {
    bool any = true;
    bool by_number = false;
    long number = 0;
    std::string uid;
};

bool matches(const series_filter &f, const series_id &s) {
    if (f.any) return true;
    if (f.by_number) return s.has_number && s.number == f.number;
    return s.has_uid && s.uid == f.uid;
}

/* Parses one file into its slices (one, or one per frame), appended to out; a file of another
 * series than `want` adds none. Everything but the sort key. */
int read_file(const entry &f, const series_filter &want, std::vector<slice> &out,
              vol_progress *prog, char err[256]) {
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
    series_id sid;
    read_series_id(ds, sid);
    if (!matches(want, sid)) { /* another series: read, not loaded */
        vol_progress_add(prog, (uint64_t)f.size);
        return 0;
    }
    E_TransferSyntax xfer = ds->getOriginalXfer();
    std::string xname;
    if (xfer == EXS_Unknown) {
        sio_fail(err, path, "unknown transfer syntax %s", xfer_label(xfer, ff, xname));
        return -1;
    }

    long frames = 1;
    if (get_is(ds, DCM_NumberOfFrames, path, &frames, err) < 0) return -1;
    if (frames < 1 || frames > VOL_MAX_DIM) {
        sio_fail(err, path, "NumberOfFrames is %ld: must be 1..%d", frames, VOL_MAX_DIM);
        return -1;
    }

    /* The pixel format is checked before decoding, as it sizes the decoder's buffer, and
     * read again after (a decoder may rewrite it). */
    pixel_format pf;
    if (read_format(ds, path, pf, err) != 0) return -1;
    std::string photo = get_text(ds, DCM_PhotometricInterpretation);
    bool mono1 = photo == "MONOCHROME1";
    if (!photo.empty() && !mono1 && photo != "MONOCHROME2") {
        char shown[48];
        snprintf(shown, sizeof shown, "%.40s", photo.c_str());
        for (char *q = shown; *q; q++)
            if ((unsigned char)*q < 0x20 || (unsigned char)*q >= 0x7f) *q = '?';
        sio_fail(err, path,
                 "PhotometricInterpretation is %s: only grey images (MONOCHROME1, MONOCHROME2) "
                 "load",
                 shown);
        return -1;
    }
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

    /* Geometry: the top level, and for each frame of a multi-frame (enhanced) image its
     * functional groups: the shared ones, then its own. */
    geom top;
    if (read_geom(ds, path, top, err) != 0) return -1;
    std::vector<geom> fg((size_t)frames, top);
    if (frames > 1) {
        DcmSequenceOfItems *per = nullptr;
        if (ds->findAndGetSequence(DCM_PerFrameFunctionalGroupsSequence, per).bad() || !per ||
            per->card() != (unsigned long)frames) {
            sio_fail(err, path,
                     "NumberOfFrames is %ld but PerFrameFunctionalGroupsSequence has %lu items: a "
                     "multi-frame image loads only with a position per frame (enhanced CT/MR)",
                     frames, per ? per->card() : 0UL);
            return -1;
        }
        DcmItem *shared = nullptr;
        if (ds->findAndGetSequenceItem(DCM_SharedFunctionalGroupsSequence, shared, 0).bad())
            shared = nullptr;
        std::string stack0;
        for (long i = 0; i < frames; i++) {
            DcmItem *own = per->getItem((unsigned long)i);
            if (apply_groups(shared, path, fg[(size_t)i], err) != 0 ||
                apply_groups(own, path, fg[(size_t)i], err) != 0)
                return -1;
            if (!fg[(size_t)i].has_pos || !fg[(size_t)i].has_orient) {
                sio_fail(err, path,
                         "frame %ld has no %s (PlanePositionSequence / PlaneOrientationSequence "
                         "in its functional groups)",
                         i + 1,
                         !fg[(size_t)i].has_pos ? "ImagePositionPatient"
                                                : "ImageOrientationPatient");
                return -1;
            }
            DcmItem *content = nullptr;
            std::string stack;
            if (own && own->findAndGetSequenceItem(DCM_FrameContentSequence, content, 0).good() &&
                content)
                stack = get_text(content, DCM_StackID);
            if (i == 0) stack0 = stack;
            if (stack != stack0) {
                sio_fail(err, path,
                         "frames 1 and %ld lie in different stacks (StackID \"%.20s\", \"%.20s\"): "
                         "only one stack per file loads",
                         i + 1, stack0.c_str(), stack.c_str());
                return -1;
            }
        }
    }

    /* The pixels. */
    DcmElement *pe = nullptr;
    if (ds->findAndGetElement(DCM_PixelData, pe).bad() || !pe) {
        sio_fail(err, path, "no PixelData (7FE0,0010)");
        return -1;
    }
    size_t count = (size_t)rows * cols, bytes = alloc / 8;
    size_t need = count * bytes * (size_t)frames;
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
        if (frames > 1)
            sio_fail(err, path,
                     "PixelData holds %zu bytes, %ld frames of %u x %u samples of %u bits need "
                     "%zu",
                     have, frames, cols, rows, alloc, need);
        else
            sio_fail(err, path, "PixelData holds %zu bytes, %u x %u samples of %u bits need %zu",
                     have, cols, rows, alloc, need);
        return -1;
    }

    bool sgn = rep == 1;
    stored_kind kind = bytes == 1 ? (sgn ? S_I8 : S_U8) : (sgn ? S_I16 : S_U16);
    int shift = (int)(high + 1 - stored);
    uint32_t mask = stored >= 32 ? 0xffffffffu : ((1u << stored) - 1);
    uint32_t sign = sgn ? (1u << (stored - 1)) : 0;
    /* MONOCHROME1 shows its lowest value white: the stored values are mirrored within their
     * range (unsigned v -> 2^bits - 1 - v, signed v -> -1 - v), so that higher is brighter. */
    int32_t flip = sgn ? -1 : (int32_t)mask;
    const char *slash = strrchr(path, '/');
    std::string name = slash ? slash + 1 : path;
    for (long fr = 0; fr < frames; fr++) {
        out.emplace_back();
        slice &s = out.back();
        s.file = &f;
        s.frame = frames > 1 ? (int)fr : -1;
        s.label = frames > 1 ? name + " frame " + std::to_string(fr + 1) : name;
        s.series = sid;
        s.rows = (int)rows, s.cols = (int)cols;
        s.kind = kind;
        s.g = fg[(size_t)fr];
        s.mono1 = mono1;
        s.data.resize(count * bytes);
        int32_t lo = INT32_MAX, hi = INT32_MIN;
        size_t base = (size_t)fr * count;
        for (size_t i = 0; i < count; i++) {
            int32_t v = extract(bytes == 1 ? p8[base + i] : p16[base + i], shift, mask, sign);
            if (mono1) v = flip - v;
            lo = std::min(lo, v), hi = std::max(hi, v);
            switch (kind) {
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
    }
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

const char *base_name(const slice &s) {
    return s.label.c_str();
}

/* "frame N: " before a message about a frame of a multi-frame file (its path names the file),
 * "" for a single-frame file. */
std::string where_s(const slice &s) {
    return s.frame >= 0 ? "frame " + std::to_string(s.frame + 1) + ": " : "";
}
#define where(s) where_s(s).c_str()

/* "3 \"AX T1\"" or the UID: how a message names a series. */
std::string series_name(const series_id &id) {
    std::string n;
    if (id.has_number) n = std::to_string(id.number);
    if (!id.desc.empty()) {
        std::string d = id.desc.substr(0, 32);
        for (char &ch : d)
            if ((unsigned char)ch < 0x20 || (unsigned char)ch >= 0x7f || ch == '"') ch = '?';
        n += (n.empty() ? "\"" : " \"") + d + "\"";
    }
    if (n.empty()) n = id.has_uid ? id.uid.substr(0, 40) : std::string("(no SeriesInstanceUID)");
    return n;
}

/* The slices' series in order of first appearance: each one's first slice and slice count. A
 * slice without a SeriesInstanceUID is a series of its own. */
struct series_group {
    const slice *first;
    size_t n;
};
std::vector<series_group> group_series(const std::vector<slice> &sl) {
    std::vector<series_group> g;
    for (const slice &s : sl) {
        bool known = false;
        for (series_group &x : g)
            if (s.series.has_uid && x.first->series.has_uid &&
                x.first->series.uid == s.series.uid) {
                x.n++;
                known = true;
                break;
            }
        if (!known) g.push_back({&s, 1});
    }
    return g;
}

int check_series(const char *dir, const std::vector<slice> &sl, char err[256]) {
    std::vector<series_group> g = group_series(sl);
    if (g.size() == 1) return 0;
    std::string list;
    for (size_t i = 0; i < g.size() && i < 3; i++)
        list += (i ? ", " : "") + series_name(g[i].first->series) + " (" + std::to_string(g[i].n) +
                (g[i].n == 1 ? " image" : " images") + ")";
    sio_fail(err, dir,
             "holds %zu series (%s%s): name one as DIR#series=NUMBER or DIR#series=UID, or put "
             "each series in a directory of its own",
             g.size(), list.c_str(), g.size() > 3 ? ", ..." : "");
    return -1;
}

/* The grid a series gives: spacing, and where it lies in the patient (placed). */
struct grid {
    double sp[3] = {1, 1, 1};
    bool placed = false;
    double m[3][3] = {{0}}, origin[3] = {0, 0, 0};
    /* Resampling (an irregular series, when allowed): n_out slices at key0 + j * step_out. */
    bool resample = false;
    int n_out = 0;
    double key0 = 0, step_out = 0;
};

/* Slices are accepted as a regular grid when every gap between neighbours is within this
 * fraction of the usual (median) gap and every slice lies within this fraction of a gap of the
 * least-squares line through the positions (dicom_load.h says why 10 %). */
constexpr double JITTER_TOL = 0.10;
/* Below this (relative) the positions count as exactly regular: no warning. */
constexpr double JITTER_QUIET = 1e-3;

/* Sorts sl, checks the spacing and sets the grid (and the volume's warnings, in notes). */
int order_slices(const char *dir, std::vector<slice> &sl, bool allow_resample, grid &gr,
                 std::vector<std::string> &notes, char err[256]) {
    const slice &s0 = sl[0];
    for (const slice &s : sl) {
        if (s.g.has_spacing != s0.g.has_spacing ||
            std::fabs(s.g.spacing[0] - s0.g.spacing[0]) > 1e-4 * s0.g.spacing[0] ||
            std::fabs(s.g.spacing[1] - s0.g.spacing[1]) > 1e-4 * s0.g.spacing[1]) {
            std::string a = s.g.has_spacing ? std::to_string(s.g.spacing[0]) + "\\" +
                                                  std::to_string(s.g.spacing[1])
                                            : "(absent)";
            std::string b = s0.g.has_spacing ? std::to_string(s0.g.spacing[0]) + "\\" +
                                                   std::to_string(s0.g.spacing[1])
                                             : "(absent)";
            sio_fail(err, s.file->path.c_str(),
                     "%sPixelSpacing %s differs from %s's %s: all slices need the same", where(s),
                     a.c_str(), base_name(s0), b.c_str());
            return -1;
        }
    }
    gr.sp[0] = s0.g.spacing[1]; /* between columns */
    gr.sp[1] = s0.g.spacing[0]; /* between rows */

    bool geo = true;
    for (const slice &s : sl) geo = geo && s.g.has_pos && s.g.has_orient;
    double n[3] = {0, 0, 0};
    const double *o = s0.g.orient;
    if (geo) {
        for (const slice &s : sl)
            for (int i = 0; i < 6; i++)
                if (std::fabs(s.g.orient[i] - o[i]) > 1e-4) {
                    sio_fail(err, s.file->path.c_str(),
                             "%sImageOrientationPatient %g\\%g\\%g\\%g\\%g\\%g differs from %s's "
                             "%g\\%g\\%g\\%g\\%g\\%g: all slices need one orientation",
                             where(s), s.g.orient[0], s.g.orient[1], s.g.orient[2], s.g.orient[3],
                             s.g.orient[4], s.g.orient[5], base_name(s0), o[0], o[1], o[2], o[3],
                             o[4], o[5]);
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
                     "%sImageOrientationPatient %g\\%g\\%g\\%g\\%g\\%g is not two orthogonal unit "
                     "vectors",
                     where(s0), o[0], o[1], o[2], o[3], o[4], o[5]);
            return -1;
        }
        for (double &c : n) c /= len;
        for (slice &s : sl) s.key = s.g.pos[0] * n[0] + s.g.pos[1] * n[1] + s.g.pos[2] * n[2];
    } else {
        for (const slice &s : sl)
            if (!s.g.has_inst) {
                sio_fail(err, s.file->path.c_str(),
                         "no InstanceNumber, and not every slice has ImagePositionPatient and "
                         "ImageOrientationPatient: cannot order the slices");
                return -1;
            }
        for (slice &s : sl) s.key = (double)s.g.inst;
    }
    std::stable_sort(sl.begin(), sl.end(),
                     [](const slice &a, const slice &b) { return a.key < b.key; });

    size_t m = sl.size();
    for (size_t k = 0; k + 1 < m; k++) {
        double gap = sl[k + 1].key - sl[k].key;
        if (geo ? gap <= 1e-4 : gap == 0) {
            sio_fail(err, dir, "%s and %s have the same %s (%g): duplicate slices",
                     base_name(sl[k]), base_name(sl[k + 1]),
                     geo ? "position along the slice normal" : "InstanceNumber", sl[k].key);
            return -1;
        }
    }
    if (!geo) {
        gr.sp[2] = s0.g.between > 0 ? s0.g.between : s0.g.thickness > 0 ? s0.g.thickness : 1;
        return 0;
    }

    /* The usual gap is the (lower) median, so that the one reported is the odd one out; the
     * spacing is the slope of the least-squares line key = a + b k. */
    std::vector<double> gaps(m - 1);
    for (size_t k = 0; k + 1 < m; k++) gaps[k] = sl[k + 1].key - sl[k].key;
    std::vector<double> sorted(gaps);
    std::sort(sorted.begin(), sorted.end());
    double median = sorted[(m - 2) / 2];
    size_t worst = 0;
    for (size_t k = 0; k + 1 < m; k++)
        if (std::fabs(gaps[k] - median) > std::fabs(gaps[worst] - median)) worst = k;
    double kbar = (double)(m - 1) / 2, sxx = 0;
    double pbar[3] = {0, 0, 0}, sxp[3] = {0, 0, 0};
    for (size_t k = 0; k < m; k++)
        for (int i = 0; i < 3; i++) pbar[i] += sl[k].g.pos[i] / (double)m;
    for (size_t k = 0; k < m; k++) {
        double dk = (double)k - kbar;
        sxx += dk * dk;
        for (int i = 0; i < 3; i++) sxp[i] += dk * (sl[k].g.pos[i] - pbar[i]);
    }
    double step[3], p0[3];
    for (int i = 0; i < 3; i++) step[i] = sxp[i] / sxx, p0[i] = pbar[i] - step[i] * kbar;
    double b = step[0] * n[0] + step[1] * n[1] + step[2] * n[2]; /* fitted gap along the normal */
    double gap_dev = std::fabs(gaps[worst] - median) / median, resid = 0;
    size_t resid_at = 0;
    for (size_t k = 0; k < m; k++) {
        double d[3], r2 = 0;
        for (int i = 0; i < 3; i++) {
            d[i] = sl[k].g.pos[i] - (p0[i] + step[i] * (double)k);
            r2 += d[i] * d[i];
        }
        if (std::sqrt(r2) / b > resid) resid = std::sqrt(r2) / b, resid_at = k;
    }

    if (gap_dev > JITTER_TOL || resid > JITTER_TOL) {
        /* A missing slice (a gap near twice the others), or no regular grid at all. */
        if (!allow_resample) {
            if (gap_dev > JITTER_TOL)
                sio_fail(err, dir,
                         "slices are not evenly spaced: %s to %s is %g apart, the usual gap is %g "
                         "(a missing slice?); gaps may differ by %.0f%%; set \"resample\": true "
                         "to resample the series onto a regular grid",
                         base_name(sl[worst]), base_name(sl[worst + 1]), gaps[worst], median,
                         JITTER_TOL * 100);
            else
                sio_fail(err, dir,
                         "slice positions stray from a regular grid: %s lies %.2g of a slice off "
                         "the line through the others (more than %.0f%%); set \"resample\": true "
                         "to resample the series onto a regular grid",
                         base_name(sl[resid_at]), resid, JITTER_TOL * 100);
            return -1;
        }
        /* Onto a regular grid along the normal at about the usual gap, from the first slice
         * to the last; the slices stay parallel (one orientation), and the in-plane drift of
         * the ends (a tilt) shears the grid as it would without resampling. */
        double span = sl[m - 1].key - sl[0].key;
        double nn = std::floor(span / median + 0.5) + 1;
        if (nn > VOL_MAX_DIM || nn < 2) {
            sio_fail(err, dir, "resampling at %g would need %.0f slices (2..%d)", median, nn,
                     VOL_MAX_DIM);
            return -1;
        }
        gr.resample = true;
        gr.n_out = (int)nn;
        gr.key0 = sl[0].key;
        gr.step_out = span / (nn - 1);
        for (int i = 0; i < 3; i++) {
            p0[i] = sl[0].g.pos[i];
            step[i] = (sl[m - 1].g.pos[i] - sl[0].g.pos[i]) / (nn - 1);
        }
        char w[512]; /* vol_warn keeps what fits */
        snprintf(w, sizeof w,
                 "slices are not evenly spaced (%.80s to %.80s is %g apart, the usual gap %g): "
                 "resampled onto %d slices %g apart, linearly along the slice normal",
                 base_name(sl[worst]), base_name(sl[worst + 1]), gaps[worst], median, gr.n_out,
                 gr.step_out);
        notes.push_back(w);
    } else if (gap_dev > JITTER_QUIET || resid > JITTER_QUIET) {
        char w[512]; /* vol_warn keeps what fits */
        snprintf(w, sizeof w,
                 "slice positions jitter: gaps %g..%g (%.80s to %.80s is %.1f%% off the usual "
                 "gap), up to %.1f%% of a slice off a regular grid; loaded on the least-squares "
                 "grid, spacing %.6g",
                 sorted[0], sorted[m - 2], base_name(sl[worst]), base_name(sl[worst + 1]),
                 gap_dev * 100, resid * 100, b);
        notes.push_back(w);
    }
    double along = step[0] * n[0] + step[1] * n[1] + step[2] * n[2];
    double side[3], sidelen = 0;
    for (int i = 0; i < 3; i++) side[i] = step[i] - along * n[i], sidelen += side[i] * side[i];
    sidelen = std::sqrt(sidelen);
    if (sidelen > 1e-3 * std::fabs(along) + 1e-6) {
        char w[512]; /* vol_warn keeps what fits */
        snprintf(w, sizeof w,
                 "the slices shift %.4g mm sideways per slice (a gantry tilt of %.2f degrees): "
                 "the grid is sheared, as the positions say",
                 sidelen, std::atan2(sidelen, std::fabs(along)) * 180 / M_PI);
        notes.push_back(w);
    }
    double between = s0.g.between;
    if (between > 0 && std::fabs(between - std::fabs(along)) > 0.01 * std::fabs(along)) {
        char w[512]; /* vol_warn keeps what fits */
        snprintf(w, sizeof w,
                 "SpacingBetweenSlices (%g) disagrees with the slice positions' spacing (%.6g): "
                 "the positions are used",
                 between, std::fabs(along));
        notes.push_back(w);
    }
    /* The patient placement: columns along the row direction, rows along the column
     * direction (both made unit: they are written to a few decimals), slices along the fitted
     * step (p = p0 + i r sx + j c sy + k step). */
    double lr = std::sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2]);
    double lc = std::sqrt(o[3] * o[3] + o[4] * o[4] + o[5] * o[5]);
    for (int i = 0; i < 3; i++) {
        gr.m[i][0] = o[i] / lr * gr.sp[0];
        gr.m[i][1] = o[3 + i] / lc * gr.sp[1];
        gr.m[i][2] = step[i];
        gr.origin[i] = p0[i];
    }
    gr.placed = true;
    gr.sp[2] = std::sqrt(step[0] * step[0] + step[1] * step[1] + step[2] * step[2]);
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

vol_type choose_type(const std::vector<slice> &sl, bool resample) {
    bool integral = !resample, all_u8 = true, all_unsigned = true;
    double lo = INFINITY, hi = -INFINITY;
    for (const slice &s : sl) {
        integral = integral && s.g.slope == 1 && std::floor(s.g.intercept) == s.g.intercept &&
                   std::fabs(s.g.intercept) < 1e9;
        all_u8 = all_u8 && s.kind == S_U8;
        all_unsigned = all_unsigned && (s.kind == S_U8 || s.kind == S_U16);
        double a = s.smin * s.g.slope + s.g.intercept, b = s.smax * s.g.slope + s.g.intercept;
        lo = std::min(lo, std::min(a, b)), hi = std::max(hi, std::max(a, b));
    }
    if (!integral) return VOL_F32;
    vol_type natural = all_u8 ? VOL_U8 : all_unsigned ? VOL_U16 : VOL_I16;
    const vol_type order[] = {natural, VOL_I16, VOL_U16};
    for (vol_type t : order)
        if (fits(lo, hi, t)) return t;
    return VOL_F32;
}

inline void put_value(vol *v, size_t at, double x) {
    switch (v->type) {
    case VOL_U8:
        ((uint8_t *)v->data)[at] = (uint8_t)x;
        break;
    case VOL_U16:
        ((uint16_t *)v->data)[at] = (uint16_t)x;
        break;
    case VOL_I16:
        ((int16_t *)v->data)[at] = (int16_t)x;
        break;
    case VOL_F32:
        ((float *)v->data)[at] = (float)x;
        break;
    }
}

void fill_slice(const slice &s, vol *v, size_t k) {
    size_t count = (size_t)v->nx * (size_t)v->ny, at = k * count;
    for (size_t i = 0; i < count; i++)
        put_value(v, at + i, stored_at(s, i) * s.g.slope + s.g.intercept);
}

/* Slice k of the resampled grid: the two slices around its position along the normal,
 * linearly weighted (in rescaled values, so the volume is f32). */
void fill_resampled(const std::vector<slice> &sl, const grid &gr, vol *v, size_t k) {
    double key = gr.key0 + gr.step_out * (double)k;
    size_t hi = 1;
    while (hi + 1 < sl.size() && sl[hi].key < key) hi++;
    const slice &a = sl[hi - 1], &b = sl[hi];
    double w = (key - a.key) / (b.key - a.key);
    w = w < 0 ? 0 : w > 1 ? 1 : w;
    size_t count = (size_t)v->nx * (size_t)v->ny, at = k * count;
    for (size_t i = 0; i < count; i++) {
        double va = stored_at(a, i) * a.g.slope + a.g.intercept;
        double vb = stored_at(b, i) * b.g.slope + b.g.intercept;
        put_value(v, at + i, va + w * (vb - va));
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
    if (files.empty()) {
        sio_fail(err, dir, "holds 0 DICOM files: a volume needs at least 2 slices");
        return -1;
    }
    std::sort(files.begin(), files.end(),
              [](const entry &a, const entry &b) { return a.name < b.name; });
    for (const entry &f : files) vol_progress_expect(prog, (uint64_t)f.size);
    return 0;
}

/* "3" (a SeriesNumber) or a UID into a filter; NULL or "" is any. */
int parse_filter(const char *dir, const char *sel, series_filter &f, char err[256]) {
    f = series_filter();
    if (!sel || !*sel) return 0;
    f.any = false;
    size_t len = strlen(sel);
    if (strspn(sel, "0123456789") == len) {
        if (len > 9) {
            sio_fail(err, dir, "series %.20s: not a SeriesNumber (too long)", sel);
            return -1;
        }
        f.by_number = true;
        f.number = strtol(sel, nullptr, 10);
        return 0;
    }
    if (len > 64 || strspn(sel, "0123456789.") != len) {
        sio_fail(err, dir, "series \"%.70s\": need a SeriesNumber (digits) or a SeriesInstanceUID",
                 sel);
        return -1;
    }
    f.uid = sel;
    return 0;
}

vol *load(const char *dir, const dicom_opts *o, vol_progress *prog, char err[256]) {
    series_filter want;
    if (parse_filter(dir, o ? o->series : nullptr, want, err) != 0) return nullptr;
    std::vector<entry> files;
    if (scan(dir, files, prog, err) != 0) return nullptr;

    std::vector<slice> sl;
    for (size_t i = 0; i < files.size(); i++) {
        size_t before = sl.size();
        if (read_file(files[i], want, sl, prog, err) != 0) return nullptr;
        if (sl.size() > (size_t)VOL_MAX_DIM) {
            sio_fail(err, dir, "holds more than %d images: more slices than a volume may have",
                     VOL_MAX_DIM);
            return nullptr;
        }
        if (before == 0 && !sl.empty()) { /* the size is known now: refuse it before reading on */
            int n[3] = {sl[0].cols, sl[0].rows, (int)std::max(files.size(), sl.size())};
            if (sio_check_count(n, dir, err) != 0) return nullptr;
        }
        for (size_t k = before; k < sl.size(); k++)
            if (sl[k].rows != sl[0].rows || sl[k].cols != sl[0].cols) {
                sio_fail(err, files[i].path.c_str(),
                         "image is %d x %d (Columns x Rows) but %s is %d x %d: all slices need one "
                         "size",
                         sl[k].cols, sl[k].rows, base_name(sl[0]), sl[0].cols, sl[0].rows);
                return nullptr;
            }
    }
    if (sl.empty()) {
        sio_fail(err, dir, "holds no image of series %s", o && o->series ? o->series : "?");
        return nullptr;
    }
    if (check_series(dir, sl, err) != 0) return nullptr;
    if (sl.size() < 2) {
        sio_fail(err, dir, "holds %zu image%s of the series: a volume needs at least 2 slices",
                 sl.size(), sl.size() == 1 ? "" : "s");
        return nullptr;
    }
    grid gr;
    std::vector<std::string> notes;
    if (order_slices(dir, sl, o && o->resample, gr, notes, err) != 0) return nullptr;
    bool mono1 = false;
    for (const slice &s : sl) mono1 = mono1 || s.mono1;
    if (mono1)
        notes.push_back("PhotometricInterpretation MONOCHROME1: the stored values are inverted "
                        "within their range (as MONOCHROME2), so that higher values are brighter");

    char verr[256];
    int nz = gr.resample ? gr.n_out : (int)sl.size();
    vol *v = vol_new(sl[0].cols, sl[0].rows, nz, choose_type(sl, gr.resample), gr.sp[0], gr.sp[1],
                     gr.sp[2], verr);
    if (!v) {
        sio_fail(err, dir, "%s", verr);
        return nullptr;
    }
    if (gr.resample) {
        for (int k = 0; k < nz; k++) fill_resampled(sl, gr, v, (size_t)k);
    } else {
        for (size_t k = 0; k < sl.size(); k++) {
            fill_slice(sl[k], v, k);
            std::vector<uint8_t>().swap(sl[k].data);
        }
    }
    if (gr.placed && vol_orient_set(v, gr.m, gr.origin, 1, verr) != 0) {
        sio_fail(err, dir, "%s", verr);
        vol_free(v);
        return nullptr;
    }
    /* x and y spacing stay PixelSpacing's exactly (the unit directions' lengths may round). */
    v->sx = gr.sp[0], v->sy = gr.sp[1];
    for (const std::string &w : notes) vol_warn(v, "%s", w.c_str());
    vol_progress_expect_finish(prog, v->bytes);
    if (vol_finish_watch(v, prog, verr) != 0) {
        sio_fail(err, dir, "%s", verr);
        vol_free(v);
        return nullptr;
    }
    return v;
}

/* The series of dir's files, from their headers (nothing past PixelData is read). */
int list_series(const char *dir, dicom_series *out, int max, char err[256]) {
    std::vector<entry> files;
    if (scan(dir, files, nullptr, err) != 0) return -1;
    struct one {
        series_id id;
        int files;
        long images;
    };
    std::vector<one> got;
    for (const entry &f : files) {
        if (check_file(f, err) != 0) return -1;
        DcmFileFormat ff;
        OFCondition c = ff.loadFileUntilTag(OFFilename(f.path.c_str()), EXS_Unknown, EGL_noChange,
                                            DCM_MaxReadLength, ERM_fileOnly, DCM_PixelData);
        if (c.bad() || !ff.getDataset()) continue; /* the load will say what is wrong */
        DcmDataset *ds = ff.getDataset();
        series_id id;
        read_series_id(ds, id);
        if (!id.has_uid) continue;
        long frames = 1;
        char ignore[256];
        if (get_is(ds, DCM_NumberOfFrames, "", &frames, ignore) <= 0 || frames < 1) frames = 1;
        bool known = false;
        for (one &g : got)
            if (g.id.uid == id.uid) {
                g.files++, g.images += frames, known = true;
                break;
            }
        if (!known) got.push_back({id, 1, frames});
    }
    int n = 0;
    for (const one &g : got) {
        if (n < max && out) {
            dicom_series &d = out[n];
            memset(&d, 0, sizeof d);
            snprintf(d.uid, sizeof d.uid, "%s", g.id.uid.c_str());
            d.has_number = g.id.has_number;
            d.number = g.id.number;
            snprintf(d.description, sizeof d.description, "%s", g.id.desc.c_str());
            d.files = g.files;
            d.images = g.images;
        }
        n++;
    }
    return n;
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

static int ready(const char *dir, char err[256]) {
    pthread_once(&init_once, init_dcmtk);
    if (!dict_loaded) {
        sio_fail(err, dir,
                 "dcmtk's data dictionary is not loaded (is dicom.dic installed, DCMDICTPATH "
                 "right?): DICOM files cannot be read");
        return -1;
    }
    return 0;
}

extern "C" vol *dicom_load_opts(const char *dir, const dicom_opts *o, vol_progress *prog,
                                char err[256]) {
    if (!dir || !*dir) {
        snprintf(err, 256, "dicom_load: no directory named");
        return nullptr;
    }
    if (ready(dir, err) != 0) return nullptr;
    try {
        return load(dir, o, prog, err);
    } catch (const std::bad_alloc &) {
        sio_fail(err, dir, "out of memory");
    } catch (const std::exception &e) {
        sio_fail(err, dir, "internal error: %.150s", e.what());
    } catch (...) {
        sio_fail(err, dir, "internal error");
    }
    return nullptr;
}

extern "C" vol *dicom_load(const char *dir, vol_progress *prog, char err[256]) {
    return dicom_load_opts(dir, nullptr, prog, err);
}

extern "C" int dicom_list_series(const char *dir, dicom_series *out, int max, char err[256]) {
    if (!dir || !*dir) {
        snprintf(err, 256, "dicom_list_series: no directory named");
        return -1;
    }
    if (ready(dir, err) != 0) return -1;
    try {
        return list_series(dir, out, max, err);
    } catch (const std::bad_alloc &) {
        sio_fail(err, dir, "out of memory");
    } catch (...) {
        sio_fail(err, dir, "internal error");
    }
    return -1;
}
