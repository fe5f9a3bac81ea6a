// A set of output files that appears in its directory together or not at all (the outputs of
// one run: trajectories, keyframes, map, report.json). docs/outputs.md describes what a user
// sees; the protocol:
//
//  1. Every file of the set is written into the hidden directory
//     <dir>/.superodom-partial-<pid>/ (inside <dir>, so that the renames below stay on one file
//     system), then flushed and fsynced. The writer holds an flock on that directory for its
//     whole life: the kernel drops the lock however the process ends (SIGKILL too), which is how
//     a later run tells the partial directory of a dead writer from that of a live one.
//  2. commit(), holding an flock on <dir> itself (one publisher at a time): a manifest of the
//     publication steps is renamed to <dir>/.superodom-committing. From here on, every byte of
//     the new set is on disk and the publication is bound to complete.
//  3. The previous set's `last` file (report.json) is unlinked first, then the members of the
//     previous set that the new set lacks, then the new files are renamed into <dir>, `last`
//     last. Renames need no data blocks: a full disk cannot stop this step half-way.
//  4. The marker is removed, then the partial directory.
//
// A reader that finds <dir>/.superodom-committing knows the set is incomplete (a writer was
// killed in step 3; outputSetProblem()). The next OutputSet on <dir> finishes that publication
// from the manifest and removes the partial directories of dead writers, one log line each.
// An OutputSet destroyed without commit() (an exception, a failed write) removes its partial
// directory: the previous set stays as it was.
#pragma once

#include <cstdio>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/io/atomic_file.h"

namespace superodom {

class OutputSet {
 public:
  using Log = std::function<void(const std::string&)>;

  // Creates `directory` if needed, recovers what dead writers left in it (see above; each
  // recovery is one `log` line), and creates this writer's partial directory. `members` are
  // every file name a set of this kind may hold: those the new set lacks are removed from
  // `directory` when it is published (a stale member of an earlier run must not pass for part
  // of this one). Throws FileWriteError.
  OutputSet(const std::string& directory, std::vector<std::string> members, Log log = {});
  ~OutputSet();
  OutputSet(const OutputSet&) = delete;
  OutputSet& operator=(const OutputSet&) = delete;

  // A file of the set written piece by piece (kept open until commit()).
  class File {
   public:
    void write(const void* data, size_t size);
    void write(const std::string& text) { write(text.data(), text.size()); }

   private:
    friend class OutputSet;
    std::string name_, path_;  // final name, path inside the partial directory
    std::FILE* file_ = nullptr;
  };
  // `name` is a plain file name (no '/', not starting with '.'), not yet in the set.
  File& open(const std::string& name);
  // A whole file of the set, written (and closed) now.
  void add(const std::string& name, const std::string& content);
  // Publishes the set (steps 1-4 above); `last` (a file of the set) is renamed last and is the
  // file readers take as the set's completion. Throws FileWriteError before anything in
  // `directory` has changed, or not at all.
  void commit(const std::string& last);

  const std::vector<std::string>& files() const { return names_; }
  const std::string& directory() const { return dir_; }
  const std::string& partialDirectory() const { return partial_; }

 private:
  void abandon() noexcept;
  void closeFds() noexcept;
  void closeFile(File& f);

  std::string dir_, partial_, partial_name_;
  std::vector<std::string> members_;
  Log log_;
  int dir_fd_ = -1;          // the output directory (flock'ed while publishing)
  int partial_fd_ = -1;      // the partial directory, flock'ed while this writer lives
  int slot_ = -1;            // in the signal-handler registry (discardUnpublishedOutputSets)
  bool publishing_ = false;  // the marker is in place: the partial directory must stay
  bool committed_ = false;
  std::vector<std::string> names_;
  std::vector<std::unique_ptr<File>> files_;
};

// Name of the marker a publication in progress (or interrupted) leaves in the directory.
extern const char* const kOutputSetCommittingMarker;  // ".superodom-committing"
// Prefix of the partial directories.
extern const char* const kOutputSetPartialPrefix;  // ".superodom-partial-"

// For readers (superodom eval, the sweep's result collection): "" when the output set in
// `directory` is not known to be incomplete, else one sentence saying why.
std::string outputSetProblem(const std::string& directory);

// Async-signal-safe: removes the files and the partial directory of every OutputSet of this
// process that is not publishing (for a handler that then ends the process, e.g. on a second
// SIGINT). A set already publishing is left to finish or to the next run's recovery.
void discardUnpublishedOutputSets() noexcept;

// Tests only: called with the name of each step of commit() ("written", "marker", "unlinked",
// "renamed <name>", "published", "cleaned"), e.g. to end the process there.
void setOutputSetCommitHookForTesting(void (*hook)(const char* step));

}  // namespace superodom
