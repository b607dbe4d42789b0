/* mhd_load.h - MetaImage volumes (ITK's MetaIO format): .mhd headers with a separate data file,
 * and .mha files whose data follows the header. Parsed and read here, no MetaIO library.
 *
 * Header: "Key = Value" lines (keys as MetaIO spells them, matched case-insensitively), at most
 * 64 KiB, ending with ElementDataFile; anything after that line is data (LOCAL) or ignored.
 * Used: ObjectType (Image, if given), NDims (3, or 4 with a last DimSize of 1), DimSize,
 * ElementSpacing (else ElementSize, else 1), ElementType, BinaryData (True; absent counts as
 * True), BinaryDataByteOrderMSB / ElementByteOrderMSB (True: big endian), CompressedData (zlib
 * or gzip stream), CompressedDataSize, HeaderSize, ElementNumberOfChannels (1 only),
 * ElementDataFile. Placement (volume.h vol_orient, ITK's world, LPS): TransformMatrix (also
 * Rotation, Orientation: each index axis' direction in turn, as ITK reads it; of NDims 4 the
 * spatial 3 x 3), default identity, scaled by the spacing, and Offset (also Position, Origin),
 * default 0; with TransformMatrix or AnatomicalOrientation the world is patient space (known).
 * AnatomicalOrientation places nothing (ITK only records it): when it disagrees with the
 * matrix (in MetaIO's letters, which name where each axis comes from: "RAI" is the identity)
 * the volume carries a warning. One of them given twice with the same value (also under two
 * names) is fine, with different values an error; CenterOfRotation is ignored, as ITK does.
 * Other keys (Comment, Name, ElementMin, ...) are ignored as MetaIO ignores them; a key given
 * twice is an error.
 * Data file: ElementDataFile = LOCAL means the data starts right after that line; otherwise it
 * names a regular file relative to the header's directory (no absolute path, no ".." component;
 * LIST and "%d" numbered-file patterns are refused). HeaderSize = N skips N bytes from the start
 * of the data file (for LOCAL: of the file itself, so N must lie past the header); -1 means the
 * data is the last bytes of the file (compressed: needs CompressedDataSize).
 * Compressed data inflates to exactly the samples' size: more is an error (never a larger
 * allocation), less or a cut stream is "truncated". Without CompressedDataSize the stream runs
 * to the end of the file. Bytes after the data (or after the compressed stream) are ignored, as
 * MetaIO and nrrd_load do, so a header that claims fewer samples than the file holds loads.
 * Types: MET_UCHAR -> u8, MET_USHORT -> u16, MET_SHORT -> i16, MET_FLOAT -> f32 as they are;
 * MET_CHAR widens to i16; MET_INT and MET_UINT become f32 (range kept, precision above 2^24
 * lost); MET_DOUBLE becomes f32 (a finite value beyond the f32 range is an error). Others are
 * refused. A NaN or infinite sample is an error (vol_finish).
 * Containment: the data file must also resolve, symlinks followed, inside the header's
 * directory (sample_io.h sio_inside): a symlink leading out is refused like "..".
 * Thread-safe (no global state). Returns a finished volume owned by the caller, or NULL with
 * err naming the file ("path: ..."). */
#ifndef COHRAY_MHD_LOAD_H
#define COHRAY_MHD_LOAD_H

#include "progress.h"
#include "volume.h"

vol *mhd_load(const char *path, vol_progress *prog, char err[256]);

#endif
