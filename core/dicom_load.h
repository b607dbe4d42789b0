/* dicom_load.h - a directory of DICOM slices (one series) into a volume, through dcmtk.
 *
 * Files: the directory's entries, not recursing. Hidden entries (name starting with '.') and
 * subdirectories are skipped; so is every entry that is not a regular file holding a DICOM
 * Part-10 file (128-byte preamble, then "DICM"), e.g. a README or a DICOMDIR-less index. An
 * entry whose real path lies outside the directory's real path (a symbolic link leading out)
 * is an error, whatever it holds: nothing outside the directory is read. At most VOL_MAX_DIM
 * DICOM files, at least 2; single-frame files only (NumberOfFrames > 1 is refused).
 * Series: every file must have the same SeriesInstanceUID (a file without one counts as its own
 * series); more than one series is an error that says how many and where, as the fix is one
 * directory per series.
 * Transfer syntaxes: implicit VR little endian, explicit VR little and big endian, deflated
 * explicit little endian, RLE lossless, JPEG (baseline, extended, lossless) and JPEG-LS
 * through dcmtk's decoders; any other (JPEG 2000, ...) is an error naming the file and syntax.
 * Pixels: SamplesPerPixel 1, BitsAllocated 8 or 16, BitsStored 1..BitsAllocated, HighBit
 * BitsStored-1..BitsAllocated-1, PixelRepresentation 0 (unsigned) or 1 (two's complement,
 * sign-extended from bit BitsStored-1 of the stored value); bits outside the stored ones are
 * ignored. Rows and Columns (2..VOL_MAX_DIM) must be the same in every file; each file may have
 * its own pixel format and rescale. PixelData shorter than Rows*Columns*BitsAllocated/8 is an
 * error. PhotometricInterpretation is not used (MONOCHROME1 loads as stored, not inverted).
 * Absent attributes default to SamplesPerPixel 1, BitsStored = BitsAllocated, HighBit =
 * BitsStored-1, PixelRepresentation 0; Rows, Columns, BitsAllocated and PixelData are required.
 * Values: RescaleSlope (default 1, must be finite and nonzero) and RescaleIntercept (default 0)
 * of each file apply to its samples: value = stored * slope + intercept, in double. Type: when
 * every file has slope 1 and an integral intercept, the type the stored samples have (u8 for
 * unsigned 8-bit, u16 for unsigned 16-bit, i16 for signed) if the series' rescaled range fits
 * it, else i16, else u16 (so CT stored unsigned with intercept -1024 becomes i16), all exact;
 * otherwise f32 (each value computed in double and rounded once), which holds any range.
 * Geometry (DESIGN.md "World space": only spacing places samples): x = columns, y = rows, z =
 * slices. When every file has ImagePositionPatient and ImageOrientationPatient (the same in all,
 * to 1e-4), slices are sorted by position along normal = row x column direction cosines; equal
 * positions are an error, z spacing is the mean gap, and a gap more than 1% off the median gap
 * is an error (a missing slice or a non-uniform series: we only hold regular grids), as is a
 * series whose positions drift across the slice plane by more than 1% of their distance along
 * the normal plus 0.001 mm (gantry tilt: a sheared grid). Otherwise slices are sorted by
 * InstanceNumber (every file needs one, no two equal) and z spacing is SpacingBetweenSlices, else
 * SliceThickness, else 1. x spacing is PixelSpacing[1] (between columns), y is PixelSpacing[0]
 * (between rows); without PixelSpacing both are 1. PixelSpacing must agree across files (to 1e-4
 * relative). Progress: each DICOM file's size is added to the total when the directory is scanned,
 * and to done once the file has been read, so a successful load ends with done == total == their
 * sum.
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

#ifdef __cplusplus
}
#endif

#endif
