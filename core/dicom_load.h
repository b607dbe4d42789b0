/* dicom_load.h - a directory of DICOM images (one series) into a volume, through dcmtk.
 *
 * Files: the directory's entries, not recursing. Hidden entries (name starting with '.') and
 * subdirectories are skipped; so is every entry that is not a regular file holding a DICOM
 * Part-10 file (128-byte preamble, then "DICM"), e.g. a README or a DICOMDIR-less index. An
 * entry whose real path lies outside the directory's real path (a symbolic link leading out)
 * is an error, whatever it holds: nothing outside the directory is read. At most VOL_MAX_DIM
 * DICOM files and slices, at least 2 slices.
 * Multi-frame (enhanced CT/MR) files: NumberOfFrames > 1 needs a PerFrameFunctionalGroupsSequence
 * item per frame; each frame's position (PlanePositionSequence), orientation
 * (PlaneOrientationSequence), pixel measures and rescale (PixelValueTransformationSequence) come
 * from its own item, else the SharedFunctionalGroupsSequence, else the top level; every frame
 * needs a position and an orientation, and all frames one StackID (one stack per file). Frames
 * are slices like single-frame files (named "FILE frame N" in messages), and may be mixed with
 * them.
 * Series: the images are grouped by SeriesInstanceUID (a file without one counts as its own
 * series). With opts->series (a SeriesNumber, all digits, or a UID) only that series is loaded
 * (the other files are parsed, their pixels not decoded); without, more than one series is an
 * error listing them (number, description, images) and saying how to name one
 * ("DIR#series=N" for vol_load). dicom_list_series() lists them for the catalog.
 * Transfer syntaxes: implicit VR little endian, explicit VR little and big endian, deflated
 * explicit little endian, RLE lossless, JPEG (baseline, extended, lossless) and JPEG-LS
 * through dcmtk's decoders; any other (JPEG 2000, ...) is an error naming the file and syntax.
 * Pixels: SamplesPerPixel 1, BitsAllocated 8 or 16, BitsStored 1..BitsAllocated, HighBit
 * BitsStored-1..BitsAllocated-1, PixelRepresentation 0 (unsigned) or 1 (two's complement,
 * sign-extended from bit BitsStored-1 of the stored value); bits outside the stored ones are
 * ignored. Rows and Columns (2..VOL_MAX_DIM) must be the same in every image; each file may have
 * its own pixel format and rescale. PixelData shorter than the frames need is an error.
 * PhotometricInterpretation MONOCHROME2 (or absent) loads as stored; MONOCHROME1 (lowest value
 * white) is inverted within the stored range (unsigned v -> 2^BitsStored - 1 - v, signed v ->
 * -1 - v) before the rescale, so that higher values are brighter as in MONOCHROME2, with a
 * warning; any other (PALETTE COLOR, RGB, ...) is an error.
 * Absent attributes default to SamplesPerPixel 1, BitsStored = BitsAllocated, HighBit =
 * BitsStored-1, PixelRepresentation 0; Rows, Columns, BitsAllocated and PixelData are required.
 * Values: RescaleSlope (default 1, must be finite and nonzero) and RescaleIntercept (default 0)
 * of each image apply to its samples: value = stored * slope + intercept, in double. Type: when
 * every image has slope 1 and an integral intercept, the type the stored samples have (u8 for
 * unsigned 8-bit, u16 for unsigned 16-bit, i16 for signed) if the series' rescaled range fits
 * it, else i16, else u16 (so CT stored unsigned with intercept -1024 becomes i16), all exact;
 * otherwise (and for a resampled series) f32, which holds any range.
 * Geometry: x = columns, y = rows, z = slices. When every image has ImagePositionPatient and
 * ImageOrientationPatient (the same in all, to 1e-4), slices are sorted by position along
 * normal = row x column direction cosines; equal positions are an error. The grid is the
 * least-squares line through the positions, p_k = p0 + k step: z spacing is |step|, and the
 * volume's placement (volume.h vol_orient, patient space LPS) is p = p0 + i sx row + j sy col +
 * k step. A series is accepted as one grid when every gap is within 10 % of the median gap and
 * every slice within 10 % of a gap of the line: positions written with few decimals jitter by
 * 1-2 % (0.1 mm rounding of 1 mm slices by up to 10 %), while a missing slice makes a gap 100 %
 * off, and a residual of a tenth of a slice displaces no sample by more than the trilinear
 * interpolation between slices already blurs. Positions off by more than 0.1 % give a warning
 * with the figures. Beyond the tolerance the series is refused naming the two files of the odd
 * gap, unless opts->resample: then it is resampled along the normal onto a regular grid from the
 * first slice to the last at about the median gap (each new slice linearly between the two
 * around it), with a warning. Slices that shift sideways along the series (a gantry tilt) give a
 * sheared grid, placed as the positions say, with a warning; a SpacingBetweenSlices that
 * disagrees with the positions by more than 1 % gives a warning. Otherwise (no positions)
 * slices are sorted by InstanceNumber (every image needs one, no two equal), z spacing is
 * SpacingBetweenSlices, else SliceThickness, else 1, and there is no placement. x spacing is
 * PixelSpacing[1] (between columns), y is PixelSpacing[0] (between rows); without PixelSpacing
 * both are 1. PixelSpacing must agree across images (to 1e-4 relative).
 * Progress: each DICOM file's size is added to the total when the directory is scanned, and to
 * done once the file has been read (or skipped as another series), so a successful load ends
 * with done == total == their sum.
 * Trust: links within the directory are followed; the checks are made when the directory is
 * scanned, so they are no sandbox against whoever can write the directory during the load.
 * Thread-safe: dcmtk's globals (its log level, set to FATAL so nothing reaches stderr, and the
 * decoder registrations) are set once under pthread_once; every load has its own dcmtk objects,
 * so loads of different directories run in parallel.
 * Returns a finished volume owned by the caller (vol_free), or NULL with err "path: problem",
 * path being the file at fault, or the directory for a problem of the series. */
#ifndef COHRAY_DICOM_LOAD_H
#define COHRAY_DICOM_LOAD_H

#include "progress.h"
#include "volume.h"

#ifdef __cplusplus
extern "C" {
#endif

/* 1 if dir is a directory holding, directly, at least one regular file that starts as a DICOM
 * Part-10 file does (only the first 132 bytes of each candidate are read; hidden entries and
 * links leading out of the directory are not read), else 0. Thread-safe. */
int dicom_dir_probe(const char *dir);

/* The series in dir (see above). prog may be NULL. */
vol *dicom_load(const char *dir, vol_progress *prog, char err[256]);

/* What a load may be told. */
typedef struct dicom_opts {
    const char *series; /* NULL or "": dir must hold one series; all digits: the series of that
                           SeriesNumber; otherwise a SeriesInstanceUID */
    int resample;       /* 1: a series too irregular for one grid is resampled (see above) */
} dicom_opts;

/* dicom_load with options (o may be NULL: none). */
vol *dicom_load_opts(const char *dir, const dicom_opts *o, vol_progress *prog, char err[256]);

/* One series of a directory, as dicom_list_series() reports it. */
typedef struct dicom_series {
    char uid[68];         /* SeriesInstanceUID (at most 64 characters) */
    int has_number;       /* SeriesNumber given */
    long number;          /* SeriesNumber */
    char description[72]; /* SeriesDescription, "" when absent (as written: any bytes) */
    int files;            /* DICOM files of the series */
    long images;          /* slices: files, or frames of multi-frame files */
} dicom_series;

/* The series dir's DICOM files hold (those with a SeriesInstanceUID), in the order their first
 * files sort by name: fills up to max entries of out (NULL: none) and returns how many there
 * are, or -1 with err when the directory cannot be scanned. Reads each file's header up to its
 * PixelData, not the pixels. Thread-safe. */
int dicom_list_series(const char *dir, dicom_series *out, int max, char err[256]);

#ifdef __cplusplus
}
#endif

#endif
