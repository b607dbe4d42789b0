/* sample_io.h - what every file loader does with sample data once its header is understood:
 * errors that name the file, reading exactly the bytes the header promises, byte swapping, and
 * converting the file's sample type into one of the volume's (u8, u16, i16, f32).
 *
 * The conversion rules are the same for every format: u8, u16, i16 and f32 are kept; i8 widens
 * to i16 exactly; the 32- and 64-bit integers and f64 become f32, which keeps their range but
 * not every value above 2^24; a finite f64 beyond the f32 range is an error (it would turn into
 * an infinity and be reported as a non-finite sample, which it is not). All functions are pure
 * apart from the FILE they are given, and thread-safe. */
#ifndef COHRAY_SAMPLE_IO_H
#define COHRAY_SAMPLE_IO_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "progress.h"
#include "volume.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum {
    SIO_U8 = 0,
    SIO_I8,
    SIO_U16,
    SIO_I16,
    SIO_U32,
    SIO_I32,
    SIO_U64,
    SIO_I64,
    SIO_F32,
    SIO_F64
} sio_type;

/* Bytes per sample in the file, and the volume type it loads as. */
size_t sio_size(sio_type t);
vol_type sio_volume_type(sio_type t);
/* "u8", "i8", "u16", "i16", "u32", "i32", "u64", "i64", "f32", "f64"; parse returns 0, or -1
 * for any other string. */
const char *sio_type_name(sio_type t);
int sio_type_parse(const char *s, sio_type *out);

/* err = "path: message". A long path keeps its end, which names the file. */
void sio_fail(char err[256], const char *path, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

/* n[0..2] each already in 2..VOL_MAX_DIM: 0 when their product fits a volume
 * (VOL_MAX_SAMPLES), else -1 with err. */
int sio_check_count(const int n[3], const char *path, char err[256]);

/* 1 when `path` lies strictly below the directory `root`, both already resolved by realpath():
 * path is root + "/" + something (root "/" holds every other absolute path). The one test of
 * "inside" for the loaders, the catalog and the static files. Pure. */
int sio_under(const char *root, const char *path);

/* 0 when `name`, a file a header at `header` refers to (relative names are relative to the
 * header's directory), resolves - symlinks and ".." followed - to a file in the header's
 * directory or below it; else -1 with err ("header: data file NAME lies outside ..."). A name
 * that does not exist passes (the loader's open then reports it in its own words). With
 * dir_only, name is a pattern of numbered files and only its directory part is checked. A header
 * in the server's data directory must not be able to show a file from elsewhere (/etc/...,
 * ../private) as a volume: every loader with a data file asks this before opening it. */
int sio_inside(const char *header, const char *name, int dir_only, char err[256]);

int sio_host_big_endian(void);

/* Reverses the bytes of each of `count` samples of `size` bytes, in place. */
void sio_swap(uint8_t *p, size_t count, size_t size);

/* Exactly `want` bytes from f's position into dst, in pieces that each add to prog (NULL ok).
 * Returns 0, or -1 with why ("truncated: it ends after N of M bytes", or the read error). */
int sio_read_exact(FILE *f, uint8_t *dst, size_t want, vol_progress *prog, char why[160]);

/* The nx*ny*nz samples of type t at src (host byte order) into v's samples (v of type
 * sio_volume_type(t)). src may be v->data when the types match. Returns 0, or -1 with err. */
int sio_convert(const void *src, sio_type t, vol *v, const char *path, char err[256]);

#ifdef __cplusplus
}
#endif
#endif
