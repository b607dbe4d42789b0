/* raw_load.c - headerless sample files (raw_load.h). The description comes from the caller, so
 * everything it says is checked before the file is touched, and the file's size is checked
 * against it before anything large is allocated. */
#include "raw_load.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

vol *raw_load(const char *path, const vol_raw_desc *d, vol_progress *prog, char err[256]) {
    if (!path || !path[0]) {
        snprintf(err, 256, "raw: no file named");
        return NULL;
    }
    if (!d) {
        sio_fail(err, path, "raw file without a description (dims, type)");
        return NULL;
    }
    for (int a = 0; a < 3; a++)
        if (d->dims[a] < 2 || d->dims[a] > VOL_MAX_DIM) {
            sio_fail(err, path, "dims[%d] = %d: each axis needs 2..%d samples", a, d->dims[a],
                     VOL_MAX_DIM);
            return NULL;
        }
    if ((unsigned)d->type > SIO_F64) {
        sio_fail(err, path, "unknown sample type %d", (int)d->type);
        return NULL;
    }
    if (sio_check_count(d->dims, path, err) != 0) return NULL;
    size_t count = (size_t)d->dims[0] * (size_t)d->dims[1] * (size_t)d->dims[2];
    size_t size = sio_size(d->type);
    size_t want = count * size; /* count <= 2^32, size <= 8: fits */

    FILE *f = fopen(path, "rb");
    if (!f) {
        sio_fail(err, path, "cannot open: %s", strerror(errno));
        return NULL;
    }
    struct stat st;
    if (fstat(fileno(f), &st) != 0 || !S_ISREG(st.st_mode)) {
        sio_fail(err, path, "not a regular file");
        fclose(f);
        return NULL;
    }
    uint64_t have = (uint64_t)st.st_size;
    if (d->offset > have || have - d->offset < want) {
        sio_fail(err, path,
                 "truncated: %llu bytes, but offset %llu + %zu samples of %zu bytes need %llu",
                 (unsigned long long)have, (unsigned long long)d->offset, count, size,
                 (unsigned long long)(d->offset + want));
        fclose(f);
        return NULL;
    }
    if (d->offset && fseeko(f, (off_t)d->offset, SEEK_SET) != 0) {
        sio_fail(err, path, "cannot seek to byte %llu: %s", (unsigned long long)d->offset,
                 strerror(errno));
        fclose(f);
        return NULL;
    }
    char verr[256], why[160];
    vol *v = vol_new(d->dims[0], d->dims[1], d->dims[2], sio_volume_type(d->type), 1, 1, 1, verr);
    if (!v) {
        sio_fail(err, path, "%s", verr);
        fclose(f);
        return NULL;
    }
    /* Types the volume keeps are read in place; the others through one temporary buffer. */
    int same = vol_type_size(v->type) == size && (d->type == SIO_U8 || d->type == SIO_U16 ||
                                                  d->type == SIO_I16 || d->type == SIO_F32);
    uint8_t *buf = same ? v->data : malloc(want);
    if (!buf) {
        sio_fail(err, path, "out of memory for %zu bytes of samples", want);
        goto fail;
    }
    vol_progress_expect(prog, want);
    vol_progress_expect_finish(prog, (uint64_t)count * vol_type_size(v->type));
    if (sio_read_exact(f, buf, want, prog, why) != 0) {
        sio_fail(err, path, "%s", why);
        goto fail;
    }
    if (size > 1 && (d->big_endian != 0) != sio_host_big_endian()) sio_swap(buf, count, size);
    if (sio_convert(buf, d->type, v, path, err) != 0) goto fail;
    if (vol_finish_watch(v, prog, verr) != 0) {
        sio_fail(err, path, "%s", verr);
        goto fail;
    }
    if (!same) free(buf);
    fclose(f);
    return v;
fail:
    if (!same) free(buf);
    vol_free(v);
    fclose(f);
    return NULL;
}
