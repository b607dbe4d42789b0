/* nifti_load.h - NIfTI volumes: nifticlib parses the header, core/nifti_load.c reads.
 *
 * Files: NIfTI-1 and NIfTI-2, single file (.nii, .nii.gz) or header/image pair (.hdr/.img, each
 * optionally gzipped; either name may be given); both endians. ANALYZE 7.5 pairs load as
 * nifticlib reads them. The named file must exist: nifticlib's habit of completing
 * a name ("x.nii" finding "x.nii.gz") is not used. The image file of a pair must resolve,
 * symlinks followed, inside the header's directory (sample_io.h sio_inside).
 * Shape: 3-D images; 4- to 7-D ones load when every axis past the third has size 1 (a single
 * time point). Each of x, y, z needs 2..VOL_MAX_DIM samples.
 * Spacing: |pixdim[1..3]|, as the header stores it; a zero or non-finite value is an error
 * (nifticlib would quietly make it 1). Placement (volume.h vol_orient): the sform when
 * sform_code > 0, else the qform (quaternion, qoffset and qfac with |pixdim|) when qform_code >
 * 0, else none (method 1: the index axes scaled by the spacing); NIfTI's RAS world becomes LPS
 * (x and y negated). A transform that is not finite or degenerate is skipped with a warning
 * (the next one is tried). A transform whose voxel size differs from pixdim by more than 0.1 %
 * is used, with a warning, and then gives the spacing; within 1e-5 (a float-stored transform)
 * the spacing stays pixdim's exactly.
 * Values are in data units: when scl_slope is finite and nonzero (0 and NaN mean "no
 * scaling", as the NIfTI spec says) each sample becomes scl_slope * raw + scl_inter, computed in
 * double. Types:
 *   - unscaled: u8, u16, i16 and f32 load as they are; i8 becomes i16; i32, u32, i64, u64 and
 *     f64 become f32, which keeps their range but rounds integers beyond 2^24 in magnitude and
 *     f64 precision; a finite f64 beyond the f32 range is an error.
 *   - scaled: f32, unless every scaled value of a u8, i8, i16 or u16 image is an integer that
 *     the unscaled type holds (slope 1, inter -1024 on typical CT data stays i16); a scaled
 *     value beyond the f32 range is an error.
 *   - complex, RGB, RGBA, binary and 128-bit types are refused.
 * A NaN or infinite sample is an error (vol_finish).
 * Thread-safe: nifticlib is only called under a mutex inside (it has global settings and is not
 * written for threads); the samples are read outside it, with zlib or stdio, so loads run in
 * parallel.
 * Returns a finished volume owned by the caller, or NULL with err starting "path: ". */
#ifndef COHRAY_NIFTI_LOAD_H
#define COHRAY_NIFTI_LOAD_H

#include "progress.h"
#include "volume.h"

vol *nifti_load(const char *path, vol_progress *prog, char err[256]);

#endif
